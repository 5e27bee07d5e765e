"""The trusted-publisher rule (los_mpc_guidance/trust.py), ROS-free."""

from __future__ import annotations

from los_mpc_guidance.trust import UNNAMED, TrustedSource

A, B = b'\x01' * 16, b'\x02' * 16


def test_empty_trust_accepts_anything() -> None:
    src = TrustedSource('/guidance/mu', '')
    src.update([('mpc_planner', A), ('intruder', B)], 2)
    assert src.foreign() == [] and src.accept(None) and src.accept(B)


def test_only_the_trusted_node_publishing_is_accepted() -> None:
    src = TrustedSource('/guidance/mu', 'mpc_planner')
    assert src.update([('mpc_planner', A)], 1) == []
    assert src.accept(None) and src.accept(A)
    assert src.foreign_dropped == 0


def test_a_second_publisher_is_named_once_and_no_message_is_used_without_a_gid() -> None:
    src = TrustedSource('/guidance/mu', 'mpc_planner')
    assert src.update([('mpc_planner', A), ('intruder', B)], 2) == ['intruder']
    assert src.update([('mpc_planner', A), ('intruder', B)], 2) == []  # reported once
    assert src.foreign() == ['intruder']
    assert not src.accept(None)  # no writer identity (Jazzy): nothing on the topic is used
    assert src.foreign_dropped == 1 and src.dropped_by['intruder'] == 1


def test_with_a_gid_the_trusted_writer_is_used_and_the_foreign_one_dropped() -> None:
    src = TrustedSource('/cmd/surge', 'autopilot')
    src.update([('autopilot', A), ('intruder', B)], 2)
    assert src.accept(A)
    assert not src.accept(B)
    assert not src.accept(b'\x03' * 16)  # a writer not in the graph
    assert src.foreign_dropped == 2


def test_a_matched_writer_the_graph_cannot_name_is_foreign() -> None:
    src = TrustedSource('/odom', 'vessel_plant')
    assert src.update([('vessel_plant', A)], 2, now=0.0) == []  # within the grace
    assert src.update([('vessel_plant', A)], 2, now=5.0) == [UNNAMED]
    assert not src.accept(None)
    src.update([('vessel_plant', A)], 1)  # it left
    assert src.foreign() == [] and src.accept(None)


def test_the_trusted_name_alone_is_not_foreign() -> None:
    src = TrustedSource('/odom', 'vessel_plant')
    src.update([], 0)
    assert src.foreign() == [] and src.accept(None)


def test_an_endpoint_the_graph_names_later_is_dropped_but_reported_only_after_a_grace() -> None:
    from los_mpc_guidance.trust import GRAPH_UNKNOWN, UNNAMED_GRACE_S
    src = TrustedSource('/cmd/surge', 'autopilot')
    assert src.update([(GRAPH_UNKNOWN, A)], 1, now=10.0) == []  # just started: not an error
    assert not src.accept(None)  # but not used either
    assert src.reportable(10.0 + UNNAMED_GRACE_S / 2) == []
    assert src.update([('autopilot', A)], 1, now=11.0) == []  # named: the trusted node
    assert src.accept(None) and src.unnamed_since is None
    assert src.update([(GRAPH_UNKNOWN, B), ('autopilot', A)], 2, now=20.0) == []
    assert src.update([(GRAPH_UNKNOWN, B), ('autopilot', A)], 2,
                      now=20.0 + UNNAMED_GRACE_S + 0.1) == [UNNAMED]


# --- writers pinned by GID (docs/security.md) ----------------------------------------------------
C = b'\x03' * 16


def test_the_trusted_writer_is_pinned_and_a_later_writer_is_dropped_not_the_pinned_one() -> None:
    src = TrustedSource('/odom', '/vessel_plant', with_gid=True)
    src.update([('/vessel_plant', A)], 1)
    assert src.pinned == A
    src.update([('/vessel_plant', A), ('/intruder', B)], 2)  # joins after the pin
    assert src.pinned == A
    assert all(src.accept(A) for _ in range(5))  # the pinned stream is untouched
    assert not src.accept(B) and not src.accept(B)
    assert src.dropped_by == {'/intruder': 2} and src.foreign_dropped == 2
    assert src.foreign() == ['/intruder']


def test_a_writer_the_graph_does_not_know_yet_is_dropped_while_the_pinned_one_is_used() -> None:
    src = TrustedSource('/odom', '/vessel_plant', with_gid=True)
    src.update([('/vessel_plant', A)], 2, now=0.0)  # a second writer matched, not yet named
    assert src.accept(A) and not src.accept(C)
    assert src.dropped_by == {UNNAMED: 1}


def test_the_same_name_in_another_namespace_is_foreign() -> None:
    src = TrustedSource('/guidance/mu_stamped', '/mpc_planner', with_gid=True)
    src.update([('/other/mpc_planner', B), ('/mpc_planner', A)], 2)
    assert src.pinned == A and src.accept(A) and not src.accept(B)
    assert src.foreign() == ['/other/mpc_planner']
    assert src.dropped_by == {'/other/mpc_planner': 1}


def test_two_writers_of_the_trusted_name_pin_none_and_a_pin_is_kept_against_a_second() -> None:
    src = TrustedSource('/cmd/stamped', '/autopilot', with_gid=True)
    src.update([('/autopilot', A), ('/autopilot', B)], 2)
    assert src.pinned is None and src.duplicates() == [A, B]
    assert not src.accept(A) and not src.accept(B)  # which one is the real one is unknown
    src = TrustedSource('/cmd/stamped', '/autopilot', with_gid=True)
    src.update([('/autopilot', A)], 1)
    src.update([('/autopilot', A), ('/autopilot', B)], 2)  # an impostor of the same name
    assert src.pinned == A and src.accept(A) and not src.accept(B)
    assert src.dropped_by == {'/autopilot (not the pinned writer)': 1}
    assert '/autopilot (not the pinned writer)' in src.foreign()


def test_a_restarted_trusted_node_is_re_pinned_only_once_its_old_writer_left() -> None:
    src = TrustedSource('/odom', '/vessel_plant', with_gid=True)
    src.update([('/vessel_plant', A)], 1)
    src.update([('/vessel_plant', A), ('/vessel_plant', B)], 2)  # the new one, old still there
    assert not src.accept(B) and src.pinned == A and src.repinned == 0
    src.update([('/vessel_plant', B)], 1)  # the old writer left: its successor is pinned
    assert src.pinned == B and src.repinned == 1
    assert src.accept(B) and not src.accept(A)


def test_a_message_from_a_successor_is_used_at_once_when_the_graph_already_shows_it() -> None:
    src = TrustedSource('/odom', '/vessel_plant', with_gid=True)
    src.update([('/vessel_plant', A)], 1)
    src.publishers = {B: '/vessel_plant'}  # the graph as read just now, without update()
    assert src.accept(B) and src.pinned == B and src.repinned == 1


def test_impostors_are_duplicates_of_a_fully_qualified_name() -> None:
    from los_mpc_guidance.trust import duplicate_nodes, fully_qualified
    graph = [('mpc_planner', '/'), ('mpc_planner', '/other'), ('autopilot', '/'),
             ('autopilot', '/'), ('vessel_plant', '/ship'), ('vessel_plant', '/ship')]
    names = {'/mpc_planner', '/autopilot', '/vessel_plant'}
    assert duplicate_nodes(graph, names) == ['/autopilot']  # /other/mpc_planner is another node
    assert duplicate_nodes(graph, {fully_qualified('vessel_plant', '/ship/')}) == [
        '/ship/vessel_plant']
    assert fully_qualified('autopilot', '/') == '/autopilot'
    assert fully_qualified('/a/b', '/ship') == '/a/b' and fully_qualified('', '/ship') == ''


def test_a_node_announces_only_its_own_readiness() -> None:
    from los_mpc_guidance.trust import ready_writer_ok
    assert ready_writer_ok('mcap_recorder', '/mcap_recorder', '/')
    assert not ready_writer_ok('mcap_recorder', '/fake', '/')
    assert not ready_writer_ok('mcap_recorder', '/other/mcap_recorder', '/')
    assert not ready_writer_ok('mcap_recorder', None, '/')  # a writer the graph cannot name
    assert ready_writer_ok('autopilot', '/ship/autopilot', '/ship')


def test_a_drop_before_the_graph_named_the_writer_is_named_once_it_does() -> None:
    """A writer's data can arrive before its node's graph entry: the drop counts as unnamed
    until the graph names the writer, then as its node's."""
    src = TrustedSource('/guidance/route', '/route_writer', with_gid=True)
    src.update([('/route_writer', A)], 2, now=0.0)  # the intruder matched, not yet named
    assert not src.accept(C) and not src.accept(C)
    assert src.dropped_by == {UNNAMED: 2} and src.foreign_dropped == 2
    src.update([('/route_writer', A), ('/intruder', C)], 2, now=0.5)
    assert src.dropped_by == {'/intruder': 2} and src.foreign_dropped == 2
    assert not src.accept(C)
    assert src.dropped_by == {'/intruder': 3}

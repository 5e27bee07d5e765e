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

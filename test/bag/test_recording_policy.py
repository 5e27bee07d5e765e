"""The recorder's policy without ROS (bag/recording.py): batching and ``stack/recorded``,
readiness and its announcements, the discovery schedule, re-subscription, sequence gaps and
duplicates, the late start and the exit lines."""

from __future__ import annotations

import errno
import math
import struct

import pytest

from los_mpc_guidance import contract
from los_mpc_guidance.bag import recording as r
from los_mpc_guidance.bag.audit import EXCLUDED_KEY, LATE_START_KEY, LOST_PREFIX, TOPICS_KEY
from los_mpc_guidance.bag.logtime import StampRule
from los_mpc_guidance.errors import BagError

S = 1_000_000_000


def _rec(topic: str = '/a', typename: str = 'std_msgs/msg/Float64', **kw: object
         ) -> r.TopicState:
    return r.TopicState(topic, typename, object(), True, False, **kw)  # type: ignore[arg-type]


def test_a_batch_is_full_at_write_batch_and_keeps_the_order() -> None:
    batch = r.WriteBatch([])
    fulls = [batch.add('/a', i, b'x', 0) for i in range(r.WRITE_BATCH)]
    assert fulls == [False] * (r.WRITE_BATCH - 1) + [True]
    items = batch.take()
    assert [i[1] for i in items] == list(range(r.WRITE_BATCH))
    assert items[0][3] == 0 and items[5][3] == 5   # no publish time: the log time stands in
    assert batch.take() == []


def test_recorded_up_to_is_the_least_progress_topic_at_whole_seconds() -> None:
    batch = r.WriteBatch(['/clock', '/cmd'])
    batch.add('/clock', 2 * S, b'', 1)
    batch.take()
    assert batch.written() is None           # /cmd has nothing yet
    batch.add('/cmd', S + 5, b'', 1)
    assert batch.written() == pytest.approx(1.000000005)
    batch.add('/cmd', S + 9, b'', 1)
    assert batch.written() is None           # still within the same second
    batch.add('/cmd', 3 * S, b'', 1)
    batch.add('/other', 9 * S, b'', 1)       # not a progress topic
    assert batch.written() == 2.0            # the least: /clock at 2 s
    assert batch.written() is None           # nothing new


def test_ready_when_every_publisher_is_matched() -> None:
    graph = {'/a': ['plant'], '/b': ['ap', 'planner'], '/stack/ready': ['plant']}
    matched = {'/a': 1, '/b': 2}
    ready, nodes, waiting = r.readiness(graph, matched.get, '/stack/ready')
    assert ready and nodes == ('ap', 'planner', 'plant') and waiting == []
    matched['/b'] = 1
    assert r.readiness(graph, matched.get, '/stack/ready') == (False, ('plant',), ['/b'])
    matched['/b'] = -1    # a re-subscription pending
    assert not r.readiness(graph, matched.get, '/stack/ready')[0]
    graph['/a'] = [r.UNKNOWN_NODE]
    matched['/b'] = 2
    assert r.readiness(graph, matched.get, '/stack/ready')[2] == ['/a']


def test_an_announcement_only_when_the_state_changes() -> None:
    ann = r.Announcement()
    assert ann.update(False, ()) == (True, False)
    assert ann.update(False, ()) == (False, False)
    assert ann.update(True, ('plant',)) == (True, True)
    assert ann.update(True, ('ap', 'plant')) == (True, True)   # ready with another node
    assert ann.update(False, ('plant',)) == (True, False)


def test_discovery_is_full_until_settled_and_then_every_full_discovery_s() -> None:
    sched = r.DiscoverySchedule(0.2)
    assert not sched.tick()                 # not settled: a full discovery
    sched.full_discovery('fp')
    sched.settled = True
    n = int(round(r.FULL_DISCOVERY_S / 0.2))
    cheap = [sched.tick() for _ in range(n)]
    assert cheap == [True] * (n - 1) + [False]
    sched.full_discovery('fp2')
    assert sched.tick() and sched.seen == 'fp2' and sched.full == 2 and sched.ticks == n + 2


def test_discovery_action_per_topic() -> None:
    rec = _rec()
    assert r.discovery_action(['a/msg/A', 'b/msg/B'], None) == 'several'
    assert r.discovery_action(['std_msgs/msg/Float64'], None) == 'subscribe'
    assert r.discovery_action(['std_msgs/msg/Float64'], rec) == 'check'
    assert r.discovery_action(['std_msgs/msg/String'], rec) == 'mismatch'


def test_resubscription_weakens_at_once_and_latches_only_before_the_first_message() -> None:
    rec = _rec()                         # reliable, volatile
    assert r.resubscription(rec, reliable=False, latched=False) == 'weaker'
    assert r.resubscription(rec, reliable=True, latched=False) is None
    assert r.resubscription(rec, reliable=True, latched=True) == 'latch'
    rec.count = 1
    assert r.resubscription(rec, reliable=True, latched=True) is None
    latched = _rec()
    latched.latched = True
    assert r.resubscription(latched, reliable=True, latched=False) == 'weaker'


def test_sequence_gaps_of_a_single_publisher_and_duplicates() -> None:
    rec = _rec()
    assert rec.sequence(5) == 0          # several publishers (unknown): not checked
    rec.set_publishers(1)
    assert [rec.sequence(s) for s in (1, 2, 5, 6)] == [0, 0, 2, 0] and rec.seq_lost == 2
    rec.set_publishers(2)
    assert rec.sequence(10) == 0 and rec.last_seq is None
    assert not rec.duplicate(1, 1)       # one subscription: nothing is a duplicate
    rec.seen = set()
    assert not rec.duplicate(1, 1) and rec.duplicate(1, 1) and rec.duplicates == 1


def _odom_cdr(sec: int, nsec: int) -> bytes:
    """The start of a CDR nav_msgs/Odometry: encapsulation header, then the header stamp."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nsec) + b'\x00' * 64


def test_a_first_odometry_late_in_simulated_time_marks_the_bag_late() -> None:
    custom: dict[str, str] = {}
    warned: list[str] = []
    rec_ = r.Recording(custom, [], True, lambda: 0, 0.5, warned.append, warned.append)
    odom = _rec('/odom', 'nav_msgs/msg/Odometry', rule=StampRule.HEADER)
    rec_.recorded['/odom'] = odom
    assert not rec_.receive(odom, _odom_cdr(3, 0), {'source_timestamp': 7}, 0.0)
    assert rec_.late.why is not None and 'the first /odom is stamped 3.000 s' in rec_.late.why
    assert custom[LATE_START_KEY] == '3.000000000' and warned
    assert rec_.counts == {'/odom': 1} and odom.first_log_ns == 3 * S


def test_an_odometry_from_the_start_is_not_late() -> None:
    custom: dict[str, str] = {}
    rec_ = r.Recording(custom, [], True, lambda: 0, 0.5, print, print)
    odom = _rec('/odom', 'nav_msgs/msg/Odometry', rule=StampRule.HEADER)
    rec_.recorded['/odom'] = odom
    rec_.receive(odom, _odom_cdr(0, 20_000_000), {}, 0.0)
    rec_.late.run(rec_.recorded, math.inf, force=True)
    assert rec_.late.why is None and 'late_start' not in custom


def test_loss_is_counted_and_stored_per_topic() -> None:
    custom: dict[str, str] = {}
    rec_ = r.Recording(custom, [], False, lambda: 0, 0.5, print, lambda _t: None)
    a = rec_.recorded['/a'] = _rec('/a')
    a.set_publishers(1)
    for seq in (1, 4):
        rec_.receive(a, b'\x00\x01\x00\x00' + b'\x00' * 8,
                     {'publication_sequence_number': seq, 'source_timestamp': seq}, 0.0)
    rec_.dds_lost('/a', 3)
    rec_.dds_lost('/unknown', 3)
    assert rec_.lost == {'/a': 5} and custom[LOST_PREFIX + '/a'] == '5'


def test_a_node_that_published_before_the_recorder_got_it_makes_the_bag_late() -> None:
    custom: dict[str, str] = {}
    late = r.LateStart(custom, False, 0.5, lambda _t: None)
    cmd = _rec('/cmd')
    cmd.first_log_ns = 2 * S
    for pub in (30, 40):
        cmd.received(pub)
    status = type('St', (), {'name': '/ap', 'values': [
        type('Kv', (), {'key': contract.PUBLISHED_PREFIX + '/cmd', 'value': '5'})()]})()
    msg = type('Msg', (), {'status': [status]})()
    import los_mpc_guidance.bag.types as bagtypes
    orig = bagtypes.deserialize
    bagtypes.deserialize = lambda data, typename: msg  # type: ignore[assignment]
    try:
        late.diagnostics(b'', 50, now=10.0)
        late.diagnostics(b'', 60, now=10.0)     # the node's first diagnostics only
    finally:
        bagtypes.deserialize = orig  # type: ignore[assignment]
    late.run({'/cmd': cmd}, now=10.1)
    assert late.why is None                      # not due yet: the data may still arrive
    late.run({'/cmd': cmd}, now=10.6)
    assert late.why == '/ap published 5 messages on /cmd before its first diagnostics, ' \
                       'the recorder got 2 of them'
    assert late.at_s == 2.0


def test_published_counters_skip_what_is_no_number() -> None:
    p = contract.PUBLISHED_PREFIX
    assert r.published_counters([(p + '/a', '3'), (p + '/b', 'x'), ('other', '1')]) == {'/a': 3}


def test_the_end_lines() -> None:
    full = OSError(errno.ENOSPC, 'No space left on device')
    assert r.unwritable_line(12.5, full, 'cannot write /odom').startswith('disk full at t = ')
    assert r.unwritable_line(None, OSError(errno.EACCES, 'no'), 'x').startswith(
        'bag unwritable at t = ?')
    err = BagError('cannot create the bag dir')
    err.__cause__ = full
    lines = r.start_error_lines(err)
    assert lines is not None and 'disk full at t = ' in lines[1]
    taken = BagError('exists already')
    taken.__cause__ = FileExistsError()
    assert r.start_error_lines(taken) is None and r.start_error_lines(ValueError()) is None
    assert r.log_seconds(None) is None and r.log_seconds(2 * S) == 2.0


def test_the_topic_filter_and_the_audit_keys() -> None:
    wanted = r.TopicFilter(False, frozenset({'/a', '/b'}), frozenset({'/rosout'}))
    assert wanted('/a') and not wanted('/c') and wanted.audit_keys() == {TOPICS_KEY: '/a,/b'}
    every = r.TopicFilter(True, frozenset(), frozenset({'/rosout'}))
    assert every('/c') and not every('/rosout')
    assert every.audit_keys() == {TOPICS_KEY: '*', EXCLUDED_KEY: '/rosout'}


def test_list_parameters_become_tuples() -> None:
    cfg = r.RecorderConfig(topics=['odom'], exclude=None)  # type: ignore[arg-type]
    assert cfg.topics == ('odom',) and cfg.exclude == ()

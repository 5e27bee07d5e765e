"""The installed ``mcap_recorder`` against a fake guidance stack over real DDS (loopback): what
it records, read back with rosbags and with mcap + mcap-ros2-support (independent of the
recorder's code); QoS matching; ``all: true`` with a late topic; sim time; SIGINT/SIGTERM;
``kill -9`` + recover; replay round trip."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import (GOLDEN, LIB, Procs, fake_stack_argv, recorder_argv, wait_for)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.errors import BagTruncatedError

pytestmark = pytest.mark.dds
TS = get_typestore(Stores.ROS2_JAZZY)
CONTRACT = {
    '/odom': 'nav_msgs/msg/Odometry', '/cmd/surge': 'std_msgs/msg/Float64',
    '/cmd/rudder': 'std_msgs/msg/Float64', '/guidance/delta': 'std_msgs/msg/Float64',
    '/guidance/cross_track_error': 'std_msgs/msg/Float64', '/guidance/mu': 'std_msgs/msg/Float64',
    '/guidance/mu_bounds': 'std_msgs/msg/Float64MultiArray',
    '/guidance/predicted_delta': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def _started(p: Procs, proc: subprocess.Popen[bytes], needle: str, timeout: float = 20.0) -> None:
    wait_for(lambda: needle in p.log(proc) or proc.poll() is not None, timeout,
             f'{needle!r} in the log')
    assert proc.poll() is None, p.log(proc)


def _run_fake(p: Procs, tmp: Path, *args: str, timeout: float = 40.0) -> dict[str, int]:
    counts = tmp / 'counts.json'
    fake = p.start('fake_stack', fake_stack_argv(counts, *args))
    try:
        rc = fake.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail('fake stack did not finish:\n' + p.log(fake))
    assert rc == 0, p.log(fake)
    return {('/' + k.lstrip('/')): v for k, v in json.loads(counts.read_text()).items()}


def _count_on_disk(mcap: Path, topic: str) -> int:
    """Messages of ``topic`` in the complete chunks of a file being written."""
    try:
        b = open_bag(mcap)
    except (OSError, ValueError):
        return 0
    return b.topics[topic].count if topic in b.topics else 0


def test_records_contract_topics_read_by_rosbags_and_mcap(procs: Procs, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    rec = procs.start('recorder', recorder_argv(bag, 'chunk_interval_s:=0.3'))
    _started(procs, rec, 'recording')
    published = _run_fake(procs, tmp_path, '--duration', '3', '--best-effort', 'cmd/rudder')
    # the recorder closes a chunk every 0.3 s: wait until the last odometry is on disk
    wait_for(lambda: _count_on_disk(bag / 'bag_0.mcap', '/odom') >= published['/odom'], 15,
             'every odometry message in the bag file')
    assert procs.stop(rec, signal.SIGINT) == 0
    assert (bag / 'metadata.yaml').is_file()
    # rosbags: every topic, type, count and rate
    with RosbagsReader(bag) as r:
        conns = {c.topic: c for c in r.connections}
        assert {t: c.msgtype for t, c in conns.items()} == CONTRACT
        for topic, n in published.items():
            got = conns[topic].msgcount
            if topic == '/cmd/rudder':      # best effort: loopback loses ~nothing
                assert 0.95 * n <= got <= n, (topic, got, n)
            else:
                assert got == n, (topic, got, n)
        times: dict[str, list[int]] = {t: [] for t in conns}
        odom_x = []
        for c, t, raw in r.messages():
            times[c.topic].append(t)
            if c.topic == '/odom':
                odom_x.append(TS.deserialize_cdr(raw, c.msgtype).pose.pose.position.x)
        assert odom_x == [float(i) for i in range(published['/odom'])]
        for topic, ts in times.items():
            if topic == '/diagnostics':   # the fake stack's final diagnostics comes at the end
                ts = ts[:-1]
            rate = (len(ts) - 1) / ((ts[-1] - ts[0]) * 1e-9)
            want = 1.0 if topic in ('/guidance/mu', '/guidance/mu_bounds',
                                    '/guidance/predicted_delta', '/diagnostics') else 50.0
            assert rate == pytest.approx(want, rel=0.15), topic
        rudder_qos = conns['/cmd/rudder'].ext.offered_qos_profiles[0]
        assert rudder_qos.reliability.name == 'BEST_EFFORT'
        assert conns['/odom'].ext.offered_qos_profiles[0].reliability.name == 'RELIABLE'
        assert conns['/odom'].digest == TS.hash_rihs01('nav_msgs/msg/Odometry')
    # mcap + mcap-ros2-support: profile, schemas, decoded values
    mcaps = sorted(bag.glob('*.mcap'))
    assert len(mcaps) == 1
    with open(mcaps[0], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(conns[t].msgcount for t in conns)
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        diag_keys = set()
        ys = []
        for _, ch, _, msg in reader.iter_decoded_messages(
                topics=['/diagnostics', '/guidance/cross_track_error']):
            if ch.topic == '/diagnostics':
                diag_keys |= {kv.key for s in msg.status for kv in s.values}
            else:
                ys.append(msg.data)
    assert {'status', 'solve_time_ms', 'deadline_misses', 'violations_at_steps'} <= diag_keys
    # y = 10 exp(-t / 2) from the fake stack's own wall clock: its first tick comes at t ~ 0,
    # later on a loaded machine (once 0.2 ms: 9.99999); the recorder kept it, and the rest
    assert ys[0] == pytest.approx(10.0, rel=0.02) and 0 < ys[-1] < ys[0]


def test_all_topics_includes_late_topic_and_sigterm_finalises(procs: Procs,
                                                              tmp_path: Path) -> None:
    bag = tmp_path / 'all'
    rec = procs.start('recorder', recorder_argv(bag, 'all:=true'))
    _started(procs, rec, 'recording all topics')
    published = _run_fake(procs, tmp_path, '--duration', '3', '--late-after', '1.0')
    assert procs.stop(rec, signal.SIGTERM) == 0
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert '/late/topic' in counts and '/rosout' not in counts
    # late/topic starts 1 s in: discovery (5 Hz poll) may miss its first few messages
    assert published['/late/topic'] - 25 <= counts['/late/topic'] <= published['/late/topic']
    assert counts['/late/topic'] > 50
    for topic in CONTRACT:
        assert counts[topic] >= 0.9 * published[topic], topic
    with RosbagsReader(bag) as r:
        assert r.message_count == sum(counts.values())


def test_sim_time_stamps(procs: Procs, tmp_path: Path) -> None:
    bag = tmp_path / 'sim'
    rec = procs.start('recorder', recorder_argv(bag, 'use_sim_time:=true'))
    _started(procs, rec, 'recording')
    _run_fake(procs, tmp_path, '--duration', '2', '--clock', '--sim-start', '1000')
    assert procs.stop(rec) == 0
    b = open_bag(bag, strict=True)
    assert b.topics['/clock'].count > 80
    stamps = [m.log_time for m in b.messages(['/odom'])]
    in_sim = [t for t in stamps if 1000 * 10**9 <= t <= 1003 * 10**9]
    assert len(in_sim) >= 0.95 * len(stamps)                  # node clock = /clock time
    assert max(stamps) < 10**15                                # never wall time (~1.8e18)


def test_kill9_keeps_chunks_and_recover_rebuilds(procs: Procs, tmp_path: Path) -> None:
    bag = tmp_path / 'killed'
    interval = 0.3
    rec = procs.start('recorder', recorder_argv(bag, f'chunk_interval_s:={interval}'))
    _started(procs, rec, 'recording')
    counts = tmp_path / 'counts.json'
    fake = procs.start('fake_stack', fake_stack_argv(counts, '--duration', '0'))
    mcap = bag / 'killed_0.mcap'

    wait_for(lambda: _count_on_disk(mcap, '/odom') >= 100, 30.0,
             '100 odometry messages on disk')
    rec.send_signal(signal.SIGKILL)
    t_kill = time.time_ns()
    assert rec.wait(timeout=10) == -signal.SIGKILL
    time.sleep(0.5)   # not a synchronisation: lets the fake stack publish on after the kill
    assert fake.poll() is None, 'the publisher was affected by the recorder being killed'
    assert procs.stop(fake, signal.SIGINT) == 0
    assert not (bag / 'metadata.yaml').exists()
    b = open_bag(bag)
    assert isinstance(b.problems[0], BagTruncatedError)
    odom = [b.decode(m) for m in b.messages(['/odom'])]
    xs = [o.pose.pose.position.x for o in odom]
    assert xs == [float(i) for i in range(len(xs))]           # a gap-free prefix
    last_pub = odom[-1].header.stamp.sec * 10**9 + odom[-1].header.stamp.nanosec
    lost_s = (t_kill - last_pub) * 1e-9
    # at most the open chunk (chunk_interval_s) plus delivery/processing lag on a busy machine
    assert lost_s < interval + 1.0, f'{lost_s:.2f} s of odometry lost (chunk interval {interval})'
    n = b.message_count
    r = subprocess.run([str(LIB / 'los_mpc_bag'), 'recover', str(bag)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    with RosbagsReader(bag) as rr:
        assert rr.message_count == n
        assert {c.topic for c in rr.connections} >= set(CONTRACT)
    assert not open_bag(bag).problems


def test_replay_round_trip(procs: Procs, tmp_path: Path) -> None:
    """los_mpc_bag replay of the golden bag, recorded again: same messages, same timing."""
    golden = open_bag(GOLDEN)
    bag = tmp_path / 'replayed'
    rec = procs.start('recorder', recorder_argv(bag))
    _started(procs, rec, 'recording')
    rate = 5.0
    play = procs.start('replay', [str(LIB / 'los_mpc_bag'), 'replay', str(GOLDEN), '--rate',
                                  str(rate), '--wait-for-subscribers', '10'])
    try:
        assert play.wait(timeout=60) == 0, procs.log(play)
    except subprocess.TimeoutExpired:
        pytest.fail('replay did not finish:\n' + procs.log(play))
    assert 'replayed 1280 messages' in procs.log(play)
    assert procs.stop(rec) == 0
    got = open_bag(bag, strict=True)
    for topic, info in golden.topics.items():
        assert got.topics[topic].count == info.count, topic
        # same content (CDR padding bytes may differ between serializers: compare decoded)
        assert [repr(got.decode(m)) for m in got.messages([topic])] == \
            [repr(golden.decode(m)) for m in golden.messages([topic])], topic
    # timing: a topic without a stamp is logged at reception (the node clock), so its span is
    # the golden span / rate; stamped ones (odom, diagnostics, clock) keep the golden stamps
    span = got.topics['/guidance/delta']
    gspan = golden.topics['/guidance/delta']
    assert (span.last_ns - span.first_ns) * 1e-9 == pytest.approx(
        (gspan.last_ns - gspan.first_ns) * 1e-9 / rate, abs=0.5)
    for topic in ('/odom', '/diagnostics'):
        for m in got.messages([topic]):
            st = got.decode(m).header.stamp
            assert m.log_time == st.sec * 10**9 + st.nanosec, topic
    for m in got.messages(['/clock']):
        c = got.decode(m).clock
        assert m.log_time == c.sec * 10**9 + c.nanosec


def test_replay_topic_filter_and_clock(procs: Procs, tmp_path: Path) -> None:
    bag = tmp_path / 'filtered'
    rec = procs.start('recorder', recorder_argv(
        bag, 'topics:=[/guidance/mu, /odom, /clock, /guidance/delta]'))
    _started(procs, rec, 'recording')
    play = procs.start('replay', [sys.executable, '-m', 'los_mpc_guidance.tools.bag_cli',
                                  'replay', str(GOLDEN), '--rate', '10', '--topics',
                                  'guidance/mu', '/guidance/delta', '--clock', '50',
                                  '--wait-for-subscribers', '10'])
    try:
        assert play.wait(timeout=60) == 0, procs.log(play)
    except subprocess.TimeoutExpired:
        pytest.fail('replay did not finish:\n' + procs.log(play))
    assert procs.stop(rec) == 0
    got = open_bag(bag, strict=True)
    assert got.topics['/guidance/mu'].count == 20
    assert got.topics['/guidance/delta'].count == 200
    assert '/odom' not in got.topics                      # filtered out
    clock = [got.decode(m).clock for m in got.messages(['/clock'])]
    assert len(clock) >= 50                               # 2 s at 50 Hz, minus start-up
    secs = [c.sec + c.nanosec * 1e-9 for c in clock]
    assert secs == sorted(secs) and 1_700_000_000 <= secs[0] <= secs[-1] <= 1_700_000_020

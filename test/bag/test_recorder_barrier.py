"""The installed recorder over DDS (loopback) with the fake stack: the start barrier
(``stack/ready``) with a publisher that appears late, a recorder started late, the metadata
agreement with publishers of one topic appearing at different times (and with other QoS), the
log times, and the audit of such bags."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import pytest
import yaml
from agreement import check_agreement
from conftest import LIB, Procs, fake_stack_argv, recorder_argv, wait_for

from los_mpc_guidance import contract
from los_mpc_guidance.bag.audit import audit_bag
from los_mpc_guidance.bag.reader import open_bag

pytestmark = pytest.mark.dds
TOPICS = ('topics:=[odom, cmd/surge, cmd/rudder, cmd/stamped, guidance/mu, guidance/mu_stamped, '
          'guidance/delta, guidance/cross_track_error, guidance/state, guidance/predicted_delta, '
          'guidance/mu_bounds, /diagnostics, /clock, late/topic]')


def _started(p: Procs, proc: subprocess.Popen[bytes], needle: str, timeout: float = 20.0) -> None:
    wait_for(lambda: needle in p.log(proc) or proc.poll() is not None, timeout,
             f'{needle!r} in the log')
    assert proc.poll() is None, p.log(proc)


def _finish(p: Procs, proc: subprocess.Popen[bytes], timeout: float = 60.0) -> None:
    try:
        rc = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail('fake stack did not finish:\n' + p.log(proc)[-3000:])
    assert rc == 0, p.log(proc)[-3000:]


def _counts(path: Path) -> dict[str, int]:
    return {('/' + k.lstrip('/')): v for k, v in json.loads(path.read_text()).items()
            if ':' not in k}


def _meta(bag: Path) -> dict[str, object]:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


@pytest.mark.parametrize('late_qos', ['latched', 'best_effort'])
def test_barrier_waits_for_a_late_publisher_and_every_reader_agrees(
        procs: Procs, tmp_path: Path, late_qos: str) -> None:
    """fake_stack starts once the recorder announces it matched it; fake_late appears 1 s in
    (publishers of late/topic and a second /diagnostics, other QoS) and publishes once the
    recorder announces it matched it too: nothing is lost, the audit says ``bag complete``,
    and Reader, AnyReader, mcap, Statistics and metadata.yaml agree on every topic."""
    bag = tmp_path / 'bag'
    rec = procs.start('recorder', recorder_argv(bag, TOPICS, 'chunk_interval_s:=0.3'))
    _started(procs, rec, 'recording')
    counts = tmp_path / 'counts.json'
    fake = procs.start('fake_stack', fake_stack_argv(
        counts, '--duration', '3', '--wait-ready', '--wait-subscribers', '20', '--stamped',
        '--late-after', '1.0', '--late-wait-ready', '--late-qos', late_qos, '--linger', '1.0'))
    _finish(procs, fake)
    published = _counts(counts)
    assert published['/late/topic'] > 50, published        # fake_late did get to publish
    # every message on disk before stopping the recorder (reliable delivery, 0.3-s chunks; a
    # bound against a hang only: a recorder starved beside busy loops once took over 20 s)
    wait_for(lambda: open_bag(bag / 'bag_0.mcap').topics.get('/late/topic') is not None
             and open_bag(bag / 'bag_0.mcap').topics['/late/topic'].count
             >= published['/late/topic'], 90, 'every late/topic message on disk')
    assert procs.stop(rec, signal.SIGINT) == 0
    log = procs.log(rec)
    assert 'ready: every publisher of' in log and 'fake_late' in log
    got = check_agreement(bag)
    for topic, n in published.items():
        if topic == '/diagnostics' and late_qos == 'best_effort':
            assert n - 2 <= got[topic] <= n, (topic, got[topic], n)
        else:
            assert got[topic] == n, (topic, got[topic], n)
    meta = _meta(bag)
    diag = [t for t in meta['topics_with_message_count']  # type: ignore[union-attr]
            if t['topic_metadata']['name'] == '/diagnostics'][0]
    # the QoS known when /diagnostics entered the bag: fake_stack's only
    assert len(diag['topic_metadata']['offered_qos_profiles']) == 1
    assert 'late_start' not in meta['custom_data']  # type: ignore[operator]
    a = audit_bag(open_bag(bag, strict=True))
    if late_qos == 'latched':
        assert a.line() == 'bag complete', a.line()
    assert a.topics['/late/topic'].expected == published['/late/topic']


def test_recorder_started_late_says_so(procs: Procs, tmp_path: Path) -> None:
    """The stack runs before the recorder exists: the recorder logs and stores that the bag
    starts late; the report says so before its figures, and the audit finds the missing start."""
    counts = tmp_path / 'counts.json'
    fake = procs.start('fake_stack', fake_stack_argv(
        counts, '--duration', '4', '--wait-subscribers', '0', '--clock', '--sim-start', '0'))
    wait_for(lambda: counts.with_suffix('.started').exists() or fake.poll() is not None, 20,
             'the fake stack to start publishing')
    bag = tmp_path / 'late'
    rec = procs.start('recorder', recorder_argv(bag, 'use_sim_time:=true'))
    _finish(procs, fake)
    assert procs.stop(rec, signal.SIGINT) == 0
    log = procs.log(rec)
    assert 'the bag starts late' in log, log[-3000:]
    custom = _meta(bag)['custom_data']
    assert 'late_start' in custom  # type: ignore[operator]
    late_s = float(custom['late_start_s'])  # type: ignore[index]
    b = open_bag(bag, strict=True)
    first_odom = min(m.log_time for m in b.messages(['/odom'])) * 1e-9
    assert late_s >= first_odom - 1e-6 and late_s > 0
    a = audit_bag(b)
    assert a.incomplete and a.late_start_s is not None and a.late_start_s > 0
    odom = a.topics['/odom']
    assert odom.missing_at_start > 0 and odom.gaps
    # the gap's start is estimated as (first recorded stamp - missing x the median period): a
    # publisher starved while the recorder was not there yet sent slower than its median, so
    # the estimate lands a little after 0 (0.13 s of a 3.1-s gap, with two other stacks
    # running); the rule is that the missing stretch is the run's start
    start, end = odom.gaps[0]
    assert 0.0 <= start <= max(0.1, 0.1 * end) and end == pytest.approx(first_odom, abs=1e-6), \
        odom.gaps
    r = subprocess.run([str(LIB / 'los_mpc_bag'), 'report', str(bag), '--out',
                        str(tmp_path / 'report')], capture_output=True, text=True, timeout=120)
    assert r.returncode == 3, r.stdout + r.stderr
    assert 'bag INCOMPLETE: ' in r.stdout and 'computed from a late start at t = ' in r.stdout


def test_log_times_follow_the_stack(procs: Procs, tmp_path: Path) -> None:
    """Under sim time: odometry and diagnostics at their header stamps, /clock at its value,
    stamped records at stamp_s, plain Float64 at the latest /clock (no steps)."""
    bag = tmp_path / 'lt'
    rec = procs.start('recorder', recorder_argv(bag, TOPICS, 'use_sim_time:=true'))
    _started(procs, rec, 'recording')
    counts = tmp_path / 'counts.json'
    fake = procs.start('fake_stack', fake_stack_argv(
        counts, '--duration', '2', '--clock', '--sim-start', '1000', '--stamped',
        '--wait-ready', '--wait-subscribers', '20'))
    _finish(procs, fake)
    assert procs.stop(rec, signal.SIGINT) == 0
    b = open_bag(bag, strict=True)
    for m in b.messages(['/odom']):
        st = b.decode(m).header.stamp
        assert m.log_time == st.sec * 10**9 + st.nanosec
    clock = []
    for m in b.messages(['/clock']):
        c = b.decode(m).clock
        assert m.log_time == c.sec * 10**9 + c.nanosec
        clock.append(m.log_time)
    for topic in ('/cmd/stamped', '/guidance/state', '/guidance/mu_stamped'):
        msgs = list(b.messages(['/' + topic.lstrip('/')]))
        assert msgs, topic
        for m in msgs:
            assert m.log_time == round(b.decode(m).data[0] * 1e9), topic
    clock_set = set(clock)
    period = int(1e9 / 50)
    surge = [m.log_time for m in b.messages(['/cmd/surge'])]
    assert surge and all(t in clock_set for t in surge)      # a /clock value, never a mix
    assert surge == sorted(surge)
    # the same tick's odometry stamp, or the one before (the /clock of that tick not yet in)
    odom = sorted(m.log_time for m in b.messages(['/odom']))
    close = sum(1 for t in surge if any(0 <= o - t <= period for o in odom[:1] + odom))
    assert close >= 0.9 * len(surge), (close, len(surge))
    assert contract.CLOCK in b.topics


def test_hold_before_the_recorder_is_no_loss(procs: Procs, tmp_path: Path) -> None:
    """Like the plant: the stack holds simulated time at 0 (publishing /clock and odometry at
    t = 0) until the recorder, started after it, has matched it. What the recorder missed of
    the hold is no loss of simulated time: the bag is complete and does not start late."""
    counts = tmp_path / 'counts.json'
    fake = procs.start('fake_stack', fake_stack_argv(
        counts, '--duration', '2', '--clock', '--sim-start', '0', '--hold', '--wait-ready',
        '--wait-subscribers', '30'))
    _started(procs, fake, 'holding simulated time')       # held odometry went out unheard
    bag = tmp_path / 'hold'
    rec = procs.start('recorder', recorder_argv(bag, 'use_sim_time:=true'))
    _finish(procs, fake)
    assert procs.stop(rec, signal.SIGINT) == 0
    published = _counts(counts)
    b = open_bag(bag, strict=True)
    assert b.topics['/odom'].count < published['/odom']             # the start of the hold
    a = audit_bag(b)
    assert a.line() == 'bag complete', a.line()
    assert a.topics['/odom'].held_at_start == published['/odom'] - b.topics['/odom'].count
    assert a.late_start_s is None
    assert 'late_start' not in _meta(bag)['custom_data']  # type: ignore[operator]
    assert 'the bag starts late' not in procs.log(rec)

"""The real stack (vessel_plant, autopilot, mpc_planner from config/guidance.yaml), free-running
at x RTF, recorded by ``mcap_recorder``; the bag is then checked (every topic present, mu
admissible at every sample, y converged). That the recorded inputs reproduce the planner's
decisions is checked on a lockstep bag, where it holds to the bit (test_bag_reproduces_mu.py)."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from conftest import LIB, REPO, Procs, recorder_argv, wait_for
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance import contract
from los_mpc_guidance.bag.audit import audit_bag
from los_mpc_guidance.bag.reader import Bag, open_bag
from los_mpc_guidance.testing.domains import leased_domain
from los_mpc_guidance.tools.bag_report import load_run
from los_mpc_guidance.tools.stack_bench import Observer

# realtime: a free-running x5 run recorded: counts and convergence (conftest: run last, not
# beside the CPU-bound half)
pytestmark = [pytest.mark.dds, pytest.mark.realtime]
CONFIG = REPO / 'config' / 'guidance.yaml'
SIM_S = 85.0  # settled (into 0.05 m) at 58 s headless; fallbacks on a loaded machine slow it
RTF = 5.0
TS = get_typestore(Stores.ROS2_JAZZY)


def _node(procs: Procs, name: str, *extra: str) -> subprocess.Popen[bytes]:
    return procs.start(name, [str(LIB / name), '--ros-args', '--params-file', str(CONFIG),
                              *extra])


def _last_status(bag: Bag) -> dict[str, dict[str, str]]:
    """node name -> the key/values of its last status recorded in ``bag``."""
    out: dict[str, dict[str, str]] = {}
    for m in bag.messages(['/diagnostics']):
        for st in bag.decode(m).status:
            out[st.name] = {v.key: v.value for v in st.values}
    return out


@pytest.fixture(scope='module')
def live_bag(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Record one SIM_S-s (simulated, x RTF) run of the stack; returns the bag directory."""
    if not (LIB / 'mpc_planner').exists():
        pytest.fail('the nodes are not installed: run scripts/setup.sh')
    with leased_domain() as domain:  # module-scoped: leased for the module's tests
        yield _record_live(tmp_path_factory, domain)


def _record_live(tmp_path_factory: pytest.TempPathFactory, domain: int) -> Path:
    import os
    tmp = tmp_path_factory.mktemp('live')
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain),
                'ROS_HOME': str(tmp / 'ros_home'), 'ROS_LOG_DIR': str(tmp / 'ros_log'),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'OPENBLAS_NUM_THREADS': '1',
                'PYTHONUNBUFFERED': '1'})
    (tmp / 'logs').mkdir()
    procs = Procs(env, tmp / 'logs')
    overlay = tmp / 'plant.yaml'
    overlay.write_text('vessel_plant:\n  ros__parameters:\n    publish_clock: true\n'
                       f'    real_time_factor: {RTF}\n    wait_for_subscribers: 3\n'
                       f'    duration: {SIM_S}\n')
    bag = tmp / 'bag'
    try:
        rec = procs.start('recorder', recorder_argv(bag, 'use_sim_time:=true'))
        wait_for(lambda: 'recording' in procs.log(rec), 20, 'the recorder')
        sim = ['-p', 'use_sim_time:=true']
        ap = _node(procs, 'autopilot', *sim)
        mpc = _node(procs, 'mpc_planner', *sim)
        plant = _node(procs, 'vessel_plant', '--params-file', str(overlay))
        try:
            rc = plant.wait(timeout=SIM_S / RTF * 4 + 60)
        except subprocess.TimeoutExpired:
            pytest.fail('the plant did not finish:\n' + procs.log(plant)[-2000:])
        assert rc == 0, procs.log(plant)[-2000:]
        for p in (mpc, ap):
            assert p.poll() is None, procs.log(p)[-2000:]
            procs.stop(p, signal.SIGINT, timeout=15)
        assert procs.stop(rec, signal.SIGINT) == 0
    finally:
        procs.close()
    return bag


def test_live_run_bag_has_every_topic(live_bag: Path) -> None:
    with RosbagsReader(live_bag) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        types = {c.topic: c.msgtype for c in r.connections}
    assert types['/odom'] == 'nav_msgs/msg/Odometry'
    assert types['/guidance/mu_bounds'] == 'std_msgs/msg/Float64MultiArray'
    assert types['/clock'] == 'rosgraph_msgs/msg/Clock'
    # 50 Hz in simulated time for SIM_S s: the plant's odometry and clock are complete
    assert counts['/odom'] >= 50 * SIM_S * 0.98 and counts['/clock'] >= 50 * SIM_S * 0.98
    # nothing lost without the bag saying so: it holds every message a node had published by
    # its last recorded status (its own published.<topic> counter) but for those its audit
    # reports missing at the start (free-running, the barrier waits for odometry readers only:
    # a loaded recorder matched the autopilot's writers 5 s late once, and the audit said so),
    # and at most a second's worth more (published after that status, before the node was
    # stopped); counters, not the order in which a loaded recorder took the topics
    b = open_bag(live_bag, strict=True)
    last = _last_status(b)
    aud = audit_bag(b)
    assert not aud.lost, aud.lost
    for node, topic, per_s, least in (('/autopilot', '/cmd/surge', 50, 0.5 * 50 * SIM_S),
                                      ('/autopilot', '/cmd/rudder', 50, 0.5 * 50 * SIM_S),
                                      ('/autopilot', '/guidance/delta', 50, 0.5 * 50 * SIM_S),
                                      ('/mpc_planner', '/guidance/mu', 1, 0.8 * SIM_S),
                                      ('/mpc_planner', '/guidance/mu_stamped', 1, 0.8 * SIM_S)):
        published = int(last[node][f'published.{topic}'])
        got, late = counts[topic], aud.topics[topic].missing_at_start
        assert published > least and published <= got + late and got <= published + per_s + 1, \
            (topic, published, got, late)
        if late:
            assert aud.late_start_s is not None and not aud.complete, (topic, aud.late_start_s)
    assert counts['/guidance/mu_bounds'] >= 0.8 * SIM_S   # the planner may come up late
    assert counts['/guidance/cross_track_error'] >= 0.5 * 50 * SIM_S
    # the plant repeats its initial odometry at t = 0 while it waits for subscribers
    odom_t = [m.log_time for m in b.messages(['/odom']) if m.log_time > 0]
    assert (len(odom_t) - 1) / ((odom_t[-1] - odom_t[0]) * 1e-9) == pytest.approx(50.0, rel=0.01)
    # the planner ticks at 1 Hz of its own clock: the stamps its mu_stamped records carry (the
    # log times are the recorder's clock, which a loaded recorder reads late: 1.07 Hz once)
    stamps = np.array([b.decode(m).data[0] for m in b.messages(['/guidance/mu_stamped'])])
    assert np.median(np.diff(stamps)) == pytest.approx(1.0, abs=0.021), stamps[:5]


def test_live_run_mu_admissible_and_y_converges(live_bag: Path) -> None:
    run = load_run(open_bag(live_bag, strict=True))
    assert run.mu[0].size >= SIM_S * 0.8
    assert run.violations_at_samples == 0
    assert run.unpaired_mu <= 5      # fallbacks at ticks before the first state (no bounds)
    assert run.violations_at_steps == 0
    m = run.metrics()
    assert m['settling_time_0.05_s'] is not None, 'y did not settle within 0.05 m'
    assert abs(run.y[1][-1]) < 0.05 and abs(run.y[1][0]) > 1.0


def test_kill9_recorder_does_not_affect_the_stack(procs: Procs, tmp_path: Path,
                                                 request: pytest.FixtureRequest) -> None:
    """kill -9 one of two recorders mid-run: the stack runs on (seen by the other recorder),
    the killed bag is readable up to its last chunk and ``recover`` makes it whole."""
    sim_s = 40.0
    overlay = tmp_path / 'plant.yaml'
    overlay.write_text('vessel_plant:\n  ros__parameters:\n    publish_clock: true\n'
                       f'    real_time_factor: {RTF}\n    wait_for_subscribers: 4\n'
                       f'    duration: {sim_s}\n')
    victim_bag, witness_bag = tmp_path / 'victim', tmp_path / 'witness'
    # what the recorders say they have taken (stack/recorded): the witness is the test's
    # instrument, and it is stopped only once it has caught up (below)
    progress = Observer(int(procs.env['ROS_DOMAIN_ID']), topics=(contract.RECORDED_UP_TO,))
    request.addfinalizer(progress.close)
    victim = procs.start('victim', recorder_argv(victim_bag, 'use_sim_time:=true',
                                                 'chunk_interval_s:=0.25'))
    witness = procs.start('witness', recorder_argv(witness_bag, 'use_sim_time:=true'))
    for r in (victim, witness):
        wait_for(lambda r=r: 'recording' in procs.log(r), 20, 'the recorders')
    sim = ['-p', 'use_sim_time:=true']
    ap = _node(procs, 'autopilot', *sim)
    mpc = _node(procs, 'mpc_planner', *sim)
    plant = _node(procs, 'vessel_plant', '--params-file', str(overlay))
    mcap = victim_bag / 'victim_0.mcap'

    def mu_on_disk() -> int:
        try:
            b = open_bag(mcap)
        except (OSError, ValueError):
            return 0
        return b.topics['/guidance/mu'].count if '/guidance/mu' in b.topics else 0
    wait_for(lambda: mu_on_disk() >= 10 or plant.poll() is not None, 60, '10 mu on disk')
    assert plant.poll() is None, 'the run ended before the kill'
    victim.send_signal(signal.SIGKILL)
    assert victim.wait(timeout=10) == -signal.SIGKILL
    try:
        assert plant.wait(timeout=sim_s / RTF * 4 + 60) == 0, procs.log(plant)[-2000:]
    except subprocess.TimeoutExpired:
        pytest.fail('the plant did not finish after the recorder was killed:\n'
                    + procs.log(plant)[-3000:])
    # a witness starved on a loaded machine lags the stack (L8: 14 simulated s at x4), and what
    # the autopilot had not yet delivered when it stops is lost to it: wait (bounded) until the
    # witness says it has taken the run to its last seconds, then stop the nodes
    wait_for(lambda: any(s.value >= sim_s - 1.0
                         for s in progress.samples(contract.RECORDED_UP_TO)),
             120, 'the witness recorder to catch up with the end of the run')
    for p in (ap, mpc):
        assert p.poll() is None, procs.log(p)[-2000:]    # still running
        procs.stop(p, signal.SIGINT, timeout=15)
    assert procs.stop(witness, signal.SIGINT) == 0
    killed = open_bag(victim_bag)
    assert killed.problems and not (victim_bag / 'metadata.yaml').exists()
    t_kill = killed.end_ns or 0
    full = open_bag(witness_bag, strict=True)
    # the stack went on after the kill: the planner ticked and the autopilot commanded to the end.
    # (Free-running at x RTF, a planner starved on a loaded machine takes /clock late, and an
    # rcl timer that fell behind skips the periods it missed instead of firing once for each:
    # L6's witness had 20 ticks where 31 simulated seconds were left. Half is "went on".)
    after = [m.log_time for m in full.messages(['/guidance/mu']) if m.log_time > t_kill]
    assert len(after) >= (sim_s - t_kill * 1e-9) * 0.5, (len(after), t_kill)
    # ... to the end (the witness has caught up, above, by /clock, cmd/stamped, guidance/state;
    # cmd/surge comes in on a queue of its own: a second of slack)
    assert (full.topics['/cmd/surge'].last_ns or 0) >= (sim_s - 2.0) * 1e9
    # everything the victim has is also in the witness' bag (same stream, up to the kill)
    # the same DDS samples (source timestamp + bytes) in both bags, up to the kill; only the
    # first ticks may be missing in one of them (its subscription matched a bit later)
    victim_mu = [(m.publish_time, m.data) for m in killed.messages(['/guidance/mu'])]
    witness_mu = {(m.publish_time, m.data) for m in full.messages(['/guidance/mu'])}
    missing = [v for v in victim_mu if v not in witness_mu]
    # (the barrier waits for odom readers: a witness starved at its start, beside two busy
    # loops, matched the planner 5 ticks after the victim did)
    assert len(victim_mu) >= 10 and missing == victim_mu[:len(missing)]
    assert len(victim_mu) - len(missing) >= 5, (len(victim_mu), len(missing))
    r = subprocess.run([str(LIB / 'los_mpc_bag'), 'recover', str(victim_bag)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    with RosbagsReader(victim_bag) as rb:
        assert rb.message_count == killed.message_count

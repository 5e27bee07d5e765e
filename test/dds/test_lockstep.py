"""Lockstep over real DDS: a run equals its headless twin, two runs are byte-identical (also
beside two busy loops), and a node that dies is named by the plant, with the configured outcome.

Lockstep makes these checks independent of the machine's load: simulated time advances only when
every node has answered the current step, so the bounds here are on values, not on wall time.
The wall-clock bounds are only the waits' timeouts (generous: a loaded 2-core machine).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import rclpy
from dds_helpers import CONFIG, Processes, Spin, stack_argv, wait_for, write_overlay
from rclpy.context import Context
from rclpy.node import Node
from shared_runs import shared_domain

from los_mpc_guidance.nodes.common import Readiness
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from los_mpc_guidance import contract as c
from los_mpc_guidance.core import frames
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.tools.twin import twin_config

# lockstep: results do not depend on the machine's pace (scripts/test.sh: the CPU-bound half)
pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

#: s: each of the two runs, compared with their twin and with each other (501 steps, 11 ticks,
#: every topic); the MPC shortens Delta first
BYTE_S = 10
#: the raw payloads compared between runs
RAW_TOPICS = (c.ODOM, c.CMD_SURGE, c.CMD_RUDDER, c.CMD_STAMPED, c.DELTA, c.CROSS_TRACK,
              c.GUIDANCE_STATE, c.MU, c.MU_STAMPED, c.MU_BOUNDS, c.PREDICTED_DELTA)
#: transient local, as a lockstep stack's publishers offer: a writer that matches this reader
#: only after the start barrier still sends the first steps (a volatile reader lost step 0 of
#: cmd/stamped in a loaded CI run)
KEEP_ALL = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_ALL)


class RawObserver(Node):
    """Keeps the serialized payload of every message on :data:`RAW_TOPICS`, in arrival order."""

    def __init__(self, context: Any) -> None:
        super().__init__('test_observer', context=context)
        self.frozen = False
        self.raw: dict[str, list[bytes]] = {t: [] for t in RAW_TOPICS}
        self._lock = threading.Lock()
        types = {'nav_msgs/msg/Odometry': 'nav_msgs.msg', 'std_msgs/msg/Float64': 'std_msgs.msg',
                 'std_msgs/msg/Float64MultiArray': 'std_msgs.msg'}
        import importlib
        subs = []
        for t in RAW_TOPICS:
            pkg, _, name = c.TYPES[t].split('/')
            cls = getattr(importlib.import_module(types[c.TYPES[t]]), name)
            subs.append(self.create_subscription(cls, t, lambda m, t=t: self._store(t, m),
                                                 KEEP_ALL, raw=True))
        # part of the start barrier, as the recorder is: ready once every topic is matched
        self.ready = Readiness(self, subs, [])
        # what every node announced on stack/ready (for failure messages)
        self.announced: dict[str, str] = {}
        from std_msgs.msg import String
        from los_mpc_guidance.nodes.common import READY_SUB_QOS
        self.create_subscription(String, c.READY, self._on_ready, READY_SUB_QOS)

        self.frozen = False

    def _on_ready(self, msg: Any) -> None:
        with self._lock:
            self.announced[msg.data.split()[0]] = msg.data

    def barrier(self, procs: Processes) -> str:
        """The start barrier as seen from here, and the plant's log (for failure messages)."""
        with self._lock:
            told = dict(self.announced)
        return (f'stack/ready: {told}; this observer ready: {self.ready.ready}; odom '
                f'publishers {self.count_publishers(c.ODOM)}\n' + procs.log('vessel_plant'))

    def missing_steps(self, n_steps: int) -> dict[str, list[int]]:
        """For the stamped topics: the 20-ms steps (0..n_steps-1) of which nothing arrived."""
        out = {}
        for topic in (c.ODOM, c.CMD_STAMPED):
            if topic == c.ODOM:
                got = {round((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec) * 50)
                       for m in self.decoded(topic)}
            else:
                got = {round(m.data[0] * 50) for m in self.decoded(topic)}
            out[topic] = sorted(set(range(n_steps)) - got)[:20]
        return out

    def _store(self, topic: str, data: bytes) -> None:
        with self._lock:
            if not self.frozen:
                self.raw[topic].append(bytes(data))

    def decoded(self, topic: str) -> list[Any]:
        from rclpy.serialization import deserialize_message
        import importlib
        pkg, _, name = c.TYPES[topic].split('/')
        cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
        with self._lock:
            return [deserialize_message(b, cls) for b in self.raw[topic]]


def _lockstep_overlay(tmp: Path, duration: float, **lockstep: Any) -> Path:
    ls = {'enabled': True, 'timeout': 60.0, **lockstep}
    return write_overlay(tmp / 'lockstep.yaml', {
        # who may command: as scripts/run_stack.sh sets it (the checks must not change a run)
        '/**': {'lockstep': ls, 'trusted': {'planner': 'mpc_planner', 'autopilot': 'autopilot',
                                            'plant': 'vessel_plant'}},
        'vessel_plant': {'publish_clock': True, 'duration': float(duration),
                         'wait_for_ready': 'autopilot,mpc_planner,test_observer',
                         'wait_timeout': 60.0}})


def _run(procs: Processes, spin: Spin, tmp: Path, duration: float) -> RawObserver:
    obs = spin.add(RawObserver(spin.ctx))
    overlay = _lockstep_overlay(tmp, duration)
    for n in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(n, stack_argv(overlay))
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, 180.0, 'the lockstep run to end')
    assert plant.returncode == 0, procs.log('vessel_plant')
    n_odom = int(round(duration * 50)) + 1
    wait_for(lambda: len(obs.raw[c.ODOM]) >= n_odom and len(obs.raw[c.CMD_STAMPED]) >= n_odom,
             20.0, lambda: 'every odometry message and its commands at the observer: '
             f'{ {t: len(v) for t, v in obs.raw.items()} } of {n_odom}; steps missing: '
             f'{obs.missing_steps(n_odom)}')
    for n in ('autopilot', 'mpc_planner'):
        assert procs.procs[n].poll() is None, procs.log(n)
        procs.stop(n)
    obs.frozen = True  # this run's messages only; and gone from the graph for the next run
    spin.ex.remove_node(obs)
    spin.nodes.remove(obs)
    obs.destroy_node()
    return obs


def _cross_track(msgs: list[Any], path: frames.StraightPath) -> tuple[np.ndarray, np.ndarray]:
    ts, ys = [], []
    for m in msgs:
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        st = frames.enu_odometry_to_ned(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y,
                                        tw.angular.z)
        ts.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        ys.append(path.errors(st.x, st.y)[1])
    return np.array(ts), np.array(ys)


@dataclass
class TwoRuns:
    """Two lockstep runs of ``BYTE_S`` on one domain, the second beside two busy loops, and the
    overlays they ran with (``<tmp>/a``, ``<tmp>/b``)."""
    first: RawObserver
    second: RawObserver
    tmp: Path


@pytest.fixture(scope='module')
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TwoRuns]:
    """The runs of the two tests below (each checks its own property of them)."""
    tmp = tmp_path_factory.mktemp('two_runs')
    with shared_domain(tmp) as (dom, env):
        procs = Processes(env, tmp / 'logs')
        ctx = Context()
        rclpy.init(context=ctx, domain_id=dom)
        spin = Spin(ctx)
        try:
            (tmp / 'a').mkdir()
            first = _run(procs, spin, tmp / 'a', BYTE_S)
            busy = [subprocess.Popen(['sh', '-c', 'while :; do :; done'], start_new_session=True)
                    for _ in range(2)]
            try:
                procs.procs.clear()
                (tmp / 'b').mkdir()
                second = _run(procs, spin, tmp / 'b', BYTE_S)
            finally:
                for b in busy:
                    os.killpg(b.pid, signal.SIGKILL)
                    b.wait(5)
            yield TwoRuns(first, second, tmp)
        finally:
            procs.close()
            spin.close()
            rclpy.try_shutdown(context=ctx)


def _assert_equals_twin(obs: RawObserver, overlay: Path, duration: float) -> None:
    twin = simulate(twin_config([CONFIG, overlay], duration))
    t, y = _cross_track(obs.decoded(c.ODOM), twin.config.path)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0.0), 'one odometry message per step, in order'
    assert len(t) == len(twin.t), (len(t), len(twin.t))
    assert np.array_equal(t, twin.t)  # the same instants to the nanosecond
    err = np.abs(y - twin.cross_track)
    print(f'lockstep vs twin: max |y - y_twin| = {err.max():.3e} m over {len(t)} odometry; '
          f'{int(np.count_nonzero(err))} not bit-identical')
    assert err.max() == 0.0, 'lockstep is bit-identical to its twin'
    mu = np.array([list(m.data[:2]) for m in obs.decoded(c.MU_STAMPED)])
    # the stack also ticks on the last odometry (t = duration), which the twin does not step past
    assert len(mu) == len(twin.sample_t) + 1 and mu[-1, 0] == duration
    mu = mu[:-1]
    assert np.array_equal(mu[:, 0], twin.sample_t), (mu[:5, 0], twin.sample_t[:5])
    dmu = np.abs(mu[:, 1] - twin.sample_mu)
    print(f'mu at {len(mu)} ticks: max |mu - mu_twin| = {dmu.max():.3e} m/s')
    assert dmu.max() == 0.0, 'lockstep is bit-identical to its twin'
    assert np.any(mu[:, 1] < -0.1)  # the run did something: Delta shortened first


def test_lockstep_run_equals_its_headless_twin(two_runs: TwoRuns) -> None:
    """Both runs (the second beside two busy loops) equal their twin to the bit, every odometry
    and every tick. ``BYTE_S`` suffices: in lockstep each step's inputs are the previous step's
    answers, so a run that parts from its twin does so at the first step whose inputs differ,
    whatever comes after; the 100-s main job's twin check (through its bag, 5001 odometry and
    100 ticks: test_run_end.py) covers the paper's whole span."""
    for obs, sub in ((two_runs.first, 'a'), (two_runs.second, 'b')):
        _assert_equals_twin(obs, two_runs.tmp / sub / 'lockstep.yaml', BYTE_S)


def test_two_lockstep_runs_are_byte_identical_also_beside_busy_loops(two_runs: TwoRuns) -> None:
    first, second = two_runs.first, two_runs.second
    for topic in RAW_TOPICS:
        a, b = first.raw[topic], second.raw[topic]
        if topic == c.ODOM and len(a) != len(b):
            ts = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                  for m in second.decoded(c.ODOM)]
            dup = [t for i, t in enumerate(ts[1:]) if t <= ts[i]]
            print('second run: duplicate/out-of-order stamps', dup[:20], ts[:5])
        assert len(a) == len(b), (topic, len(a), len(b))
        diff = [i for i, (x, z) in enumerate(zip(a, b)) if x != z]
        assert not diff, f'{topic}: {len(diff)} payloads differ, first at #{diff[0]}'
    assert len(first.raw[c.ODOM]) == BYTE_S * 50 + 1


@pytest.mark.dds_half  # lockstep.timeout (3 s) of a killed autopilot: waiting, in the dds half
@pytest.mark.parametrize('outcome', ['stop', 'free_run'])
def test_killed_autopilot_is_named_and_the_outcome_follows(
        procs: Processes, spin: Spin, tmp_path: Path, outcome: str) -> None:
    obs = spin.add(RawObserver(spin.ctx))
    overlay = _lockstep_overlay(tmp_path, 1000.0, timeout=3.0, on_timeout=outcome)
    for n in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(n, stack_argv(overlay))
    wait_for(lambda: len(obs.raw[c.ODOM]) > 200, 60.0,
             lambda: 'the lockstep run going; ' + obs.barrier(procs))
    ap = procs.procs['autopilot']
    os.killpg(ap.pid, signal.SIGKILL)
    ap.wait(5)
    plant = procs.procs['vessel_plant']
    log = lambda: procs.log('vessel_plant')  # noqa: E731
    wait_for(lambda: 'lockstep: waiting' in log(), 30.0, 'the plant to say whom it waits for')
    assert 'autopilot' in log().split('lockstep: waiting', 1)[1].splitlines()[0], log()
    if outcome == 'stop':
        wait_for(lambda: plant.poll() is not None, 30.0, 'the plant to stop the run')
        assert plant.returncode == 1, log()
        # one line: where the run was cut, of what, and who answered no step for how long
        assert re.search(r'run cut at t = [0-9.]+ of 1000\.0 s: autopilot answered no step for '
                         r'3\.0 s \(lockstep\.timeout; no cmd/stamped for t = ', log()), log()
        assert 'Traceback' not in log()
    else:
        wait_for(lambda: 'running on freely' in log(), 30.0, 'the plant to run on')
        assert re.search(r'lockstep left at t = [0-9.]+ of 1000\.0 s: autopilot answered no '
                         r'step for 3\.0 s', log()), log()
        n = len(obs.raw[c.ODOM])
        # 4 s of simulated time after the free run began (200 steps)
        wait_for(lambda: len(obs.raw[c.ODOM]) > n + 200, 30.0, 'odometry after the timeout')
        assert plant.poll() is None, log()
        assert 'cmd_timeout' in log()
        # simulated time goes on in whole 20-ms steps, and with the commands zero after
        # cmd_timeout (0.5 s) the vessel coasts: its surge speed falls (held at u_d = 0.2 m/s
        # while commanded; zero thrust: about -0.007 m/s^2 of drag at 0.2 m/s)
        odom = obs.decoded(c.ODOM)[n:]
        ts = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in odom])
        assert np.allclose(np.diff(ts), 0.02, atol=1e-6), np.diff(ts)[:10]
        # from 1 s on (the last command, stamped at the kill, is held for cmd_timeout)
        u = np.array([m.twist.twist.linear.x for m in odom])[ts >= ts[0] + 1.0]
        assert np.all(np.diff(u) < 0.0), 'surge speed not falling without commands'
        assert u[-1] < u[0] - 0.01, (u[0], u[-1])


@pytest.mark.dds_half  # a recorder stopped for seconds: waiting, in the dds half
def test_a_stalled_recorder_slows_the_run_and_loses_nothing(tmp_path: Path,
                                                            ros_env: dict[str, str],
                                                            ros_domain_id: int) -> None:
    """SIGSTOP the recorder mid-run (a recorder starved of CPU, in the extreme): the plant waits
    for it at the next planner instant and says so; after SIGCONT the run ends and the bag is
    complete (the audit finds every message the nodes counted)."""
    from los_mpc_guidance.testing import assert_bag_complete, read_run
    from los_mpc_guidance.tools.stack_bench import Stack
    stack = Stack(ros_domain_id, tmp_path, env=ros_env, params={
        '/**': {'use_sim_time': True, 'lockstep.enabled': True},
        'vessel_plant': {'use_sim_time': False, 'publish_clock': True, 'duration': 20.0,
                         'wait_for_ready': 'mcap_recorder,autopilot,mpc_planner'},
        'mcap_recorder': {'output_dir': str(tmp_path / 'bag')}})
    try:
        for n in ('mcap_recorder', 'vessel_plant', 'autopilot', 'mpc_planner'):
            stack.start(n)
        rec, plant = stack['mcap_recorder'], stack['vessel_plant']
        wait_for(lambda: (tmp_path / 'bag').is_dir() and 'simulated time starts'
                 in plant.log_text(), 90.0, 'the run to start')
        os.kill(rec.pid, signal.SIGSTOP)
        try:
            wait_for(lambda: 'for mcap_recorder' in plant.log_text(), 60.0,
                     lambda: 'the plant to wait for the stopped recorder:\n' + plant.log_text())
            assert plant.alive()
        finally:
            os.kill(rec.pid, signal.SIGCONT)
        wait_for(lambda: not plant.alive(), 180.0, 'the run to end')
        assert plant.returncode() == 0, plant.log_text()
    finally:
        stack.stop_all()
    assert 'running on without waiting' not in plant.log_text()
    run = read_run(tmp_path / 'bag')
    assert_bag_complete(run)
    assert len(run.ticks) == 21

"""Live parameter changes over DDS, in lockstep: a change is applied at the next tick (README,
"Parameters": "Live" means the change is applied at the next tick).

The run is held at a known instant: this test's gate node takes the recorder's place in the
plant's start barrier (``wait_for_ready``) and reports on ``stack/recorded`` that it has written
up to P - 1.5 s, so the plant integrates to t = P and holds before publishing the odometry of P
(README, "The lockstep handshake", 4). Every node has then answered every step before P. The
parameter is set while the run is held, and the gate lets the run go on. So the change falls
between the steps P - 0.02 s and P on every machine, loaded or not: the run equals the headless
twin of the unchanged configuration up to P (bit for bit), and differs from it after the next
tick of the node whose parameter changed, in the way the parameter says.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from dds_helpers import CONFIG, Processes, Spin, stack_argv, wait_for, write_overlay
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray, String

from los_mpc_guidance import contract as c
from los_mpc_guidance.core import frames
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.nodes.common import PROGRESS_QOS, READY_QOS
from los_mpc_guidance.tools.twin import twin_config

# lockstep: the outcome does not depend on the machine's pace
pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

HOLD_S = 1.0  # P: the change falls between the steps P - 0.02 s and P (a planner instant)
SIM_S = 3.0  # s simulated: two planner ticks after the change
KEEP_ALL = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_ALL)


class Gate(Node):
    """In the recorder's place: announces ready, records the run, holds it at ``HOLD_S``."""

    def __init__(self, context: Any) -> None:
        super().__init__('mcap_recorder', context=context)
        self._lock = threading.Lock()
        self.odom: list[tuple[float, float, float]] = []  # t, x ENU, y ENU
        self.state: list[list[float]] = []  # guidance/state records
        self.mu: list[list[float]] = []  # guidance/mu_stamped records
        self.bounds: list[list[float]] = []  # guidance/mu_bounds
        self.diag: list[dict[str, str]] = []  # the planner's tick statuses
        subs = [
            self.create_subscription(Odometry, c.ODOM, self._on_odom, KEEP_ALL),
            self.create_subscription(Float64MultiArray, c.GUIDANCE_STATE,
                                     lambda m: self._keep(self.state, m), KEEP_ALL),
            self.create_subscription(Float64MultiArray, c.MU_STAMPED,
                                     lambda m: self._keep(self.mu, m), KEEP_ALL),
            self.create_subscription(Float64MultiArray, c.MU_BOUNDS,
                                     lambda m: self._keep(self.bounds, m), KEEP_ALL)]
        self.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, KEEP_ALL)
        self.recorded = self.create_publisher(Float64, c.RECORDED_UP_TO, PROGRESS_QOS)
        self.up_to = HOLD_S - 1.5
        self.create_timer(0.05, lambda: self.recorded.publish(Float64(data=self.up_to)))
        # the recorder's announcement lists the nodes whose publishers it has matched
        self._subs = subs
        self._ready = self.create_publisher(String, c.READY, READY_QOS)
        self._said = ''
        self.create_timer(0.05, self._announce)

    def _announce(self) -> None:
        names = {i.node_name for s in self._subs
                 for i in self.get_publishers_info_by_topic(s.topic_name)}
        ok = (all(s.get_publisher_count() > 0 for s in self._subs)
              and self.recorded.get_subscription_count() > 0)
        text = c.format_ready(self.get_name(), ok, tuple(sorted(names)))
        if text != self._said:
            self._said = text
            self._ready.publish(String(data=text))

    def _on_odom(self, m: Odometry) -> None:
        p = m.pose.pose.position
        with self._lock:
            self.odom.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, p.x, p.y))

    def _keep(self, into: list[list[float]], m: Float64MultiArray) -> None:
        with self._lock:
            into.append([float(x) for x in m.data])

    def _on_diag(self, m: DiagnosticArray) -> None:
        with self._lock:
            for st in m.status:
                v = {kv.key: kv.value for kv in st.values}
                if st.name == '/mpc_planner' and 'tick_time' in v:
                    self.diag.append(v)

    def snapshot(self) -> dict[str, list[Any]]:
        with self._lock:
            return {'odom': list(self.odom), 'state': list(self.state), 'mu': list(self.mu),
                    'bounds': list(self.bounds), 'diag': list(self.diag)}


def _set(spin: Spin, node: str, params: dict[str, float]) -> None:
    client = AsyncParameterClient(spin.nodes[0], node)
    assert client.wait_for_services(timeout_sec=30.0), f'{node} parameter services'
    fut = client.set_parameters([Parameter(k, value=v) for k, v in params.items()])
    wait_for(fut.done, 30.0, f'{node} to answer the parameter change')
    for r in fut.result().results:
        assert r.successful, (node, params, r.reason)


def _held_run(procs: Processes, spin: Spin, tmp: Path,
              change: dict[str, dict[str, float]]) -> tuple[dict[str, list[Any]], Path]:
    gate = spin.add(Gate(spin.ctx))
    overlay = write_overlay(tmp / 'lockstep.yaml', {
        '/**': {'lockstep': {'enabled': True, 'timeout': 120.0}},
        'vessel_plant': {'publish_clock': True, 'duration': SIM_S,
                         'wait_for_ready': 'autopilot,mpc_planner,mcap_recorder',
                         'wait_timeout': 60.0}})
    for n in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(n, stack_argv(overlay))
    n_before = int(round(HOLD_S * 50))  # odometry 0 .. P - 0.02
    wait_for(lambda: len(gate.snapshot()['odom']) >= n_before
             and len(gate.snapshot()['state']) >= n_before, 120.0,
             lambda: 'the run to reach the hold:\n' + procs.log('vessel_plant'))
    # the plant's own word that it holds (after 1 s): it has integrated to P and waits for
    # the recorder, so every node has answered the steps before P
    wait_for(lambda: 'for mcap_recorder' in procs.log('vessel_plant'), 60.0,
             lambda: 'the plant to say it holds for the recorder:\n' + procs.log('vessel_plant'))
    held = gate.snapshot()
    assert held['odom'][-1][0] == pytest.approx(HOLD_S - 0.02), 'held before P'
    for node, params in change.items():
        _set(spin, node, params)
    assert len(gate.snapshot()['odom']) == n_before, 'the run stayed held during the change'
    gate.up_to = 1e9
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, 120.0, 'the run to end')
    assert plant.returncode == 0, procs.log('vessel_plant')
    n = int(round(SIM_S * 50)) + 1
    wait_for(lambda: len(gate.snapshot()['odom']) >= n and len(gate.snapshot()['state']) >= n,
             20.0, 'every odometry message and guidance state at the gate')
    return gate.snapshot(), overlay


def _compare(run: dict[str, list[Any]], overlay: Path) -> tuple[Any, np.ndarray, np.ndarray]:
    """The unchanged twin, |y - y_twin| at every odometry and |mu - mu_twin| at every tick."""
    twin = simulate(twin_config([CONFIG, overlay], SIM_S))
    path = twin.config.path
    t = np.array([o[0] for o in run['odom']])
    assert np.array_equal(t, twin.t), 'one odometry per step, at the twin instants'
    y = np.array([path.errors(*frames.enu_to_ned_position(o[1], o[2]))[1] for o in run['odom']])
    mu = np.array(run['mu'])[:len(twin.sample_t)]
    assert np.array_equal(mu[:, 0], twin.sample_t)
    return twin, np.abs(y - twin.cross_track), np.abs(mu[:, 1] - twin.sample_mu)


def _first_diff(t: np.ndarray, err: np.ndarray) -> float:
    bad = np.flatnonzero(err > 1e-9)
    assert bad.size, 'the change changed nothing'
    return float(t[bad[0]])


# (nodes and values set while held at P, and what the change does)
CASES = {
    # the planner's weight on y: tick P solves another problem (its mu differs at P, not before)
    'mpc.k_y': ({'mpc_planner': {'mpc.k_y': 0.0006}}, 'planner'),
    # the stability set: alpha of (12) halves the interval [alpha lambda1, alpha lambda2] of
    # tick P, and mu (at the interval's end at P) with it
    'stability.alpha': ({'mpc_planner': {'stability.alpha': 0.5},
                         'autopilot': {'stability.alpha': 0.5}}, 'planner'),
    # the path, 1 m north (ENU): the autopilot's y at step P is 1 m larger
    'path.y0': ({'autopilot': {'path.y0': 1.0}, 'mpc_planner': {'path.y0': 1.0}}, 'autopilot'),
    # the current: the plant's first integration after the hold drifts north
    'current.y': ({'vessel_plant': {'current.y': 0.1}}, 'plant'),
    # mu older than 0.5 s is replaced by 0 (Delta held): from P + 0.52 s on, not before
    'mu_timeout': ({'autopilot': {'mu_timeout': 0.5}}, 'timeout'),
    # the planner's gate: the fixes farther than 3.95 m from the origin (y_enu < -3.95 until
    # about P + 0.5 s) are dropped from the odometry after tick P on, counted, and never used
    'plausibility.max_position': ({'mpc_planner': {'plausibility.max_position': 3.95}},
                                  'gate'),
}


@pytest.mark.parametrize('name', list(CASES))
def test_live_change_applies_at_the_next_tick(procs: Processes, spin: Spin, tmp_path: Path,
                                               name: str) -> None:
    change, kind = CASES[name]
    run, overlay = _held_run(procs, spin, tmp_path, change)
    twin, dy, dmu = _compare(run, overlay)
    t, ticks = twin.t, twin.sample_t
    at_p = int(np.flatnonzero(ticks == HOLD_S)[0])
    k_p = int(np.flatnonzero(t == HOLD_S)[0])
    # nothing differs before the change: the odometry up to P (integrated before it) and the
    # ticks before P equal the unchanged run's to the bit
    assert dy[:k_p + 1].max() == 0.0, 'odometry differs from the twin before P'
    assert dmu[:at_p].max() == 0.0, 'mu differs from the twin before P'
    states = np.array([s[:4] for s in run['state'][:len(t)]])  # [t, Delta, mu applied, y]
    assert np.array_equal(states[:, 0], t)
    assert np.abs(states[:k_p, 3] - twin.cross_track[:k_p]).max() == 0.0
    if kind == 'gate':
        diag = {float(d['tick_time']): int(d['odom_implausible']) for d in run['diag']}
        assert diag[HOLD_S] == 0 and diag[HOLD_S + 1.0] > 0, diag
        # dropped and never used: the run is the unchanged one (the tick at P + 1 has a fix)
        assert dy.max() == 0.0 and dmu.max() == 0.0
        return
    first = _first_diff(t, dy)
    if kind == 'planner':
        assert dmu[at_p] > 1e-6, f'mu at the tick P = {HOLD_S} s is unchanged'
        assert HOLD_S < first <= HOLD_S + 1.0
    if name == 'stability.alpha':
        b = run['bounds'][at_p]  # [low, high, alpha lambda1, alpha lambda2] of tick P
        assert b[2] == pytest.approx(0.5 * twin.sample_lambda1[at_p], rel=1e-9), b
        assert b[3] == pytest.approx(0.5 * twin.sample_lambda2[at_p], rel=1e-9), b
    if kind == 'autopilot':
        # the guidance state of step P is already on the new line, the odometry after it moves
        assert states[k_p, 3] - twin.cross_track[k_p] == pytest.approx(1.0, abs=1e-9)
        assert first == pytest.approx(HOLD_S + 0.02)
    if kind == 'plant':
        assert first == pytest.approx(HOLD_S + 0.02)
    if kind == 'timeout':
        # mu of tick P is used while it is at most 0.5 s old, then replaced by 0 (the state of
        # a step carries the mu applied up to it: of step P the tick before's, of P + 0.52 s
        # the last fresh one)
        fresh = (t > HOLD_S + 1e-9) & (t <= HOLD_S + 0.52 + 1e-9)
        stale = (t > HOLD_S + 0.52 + 1e-9) & (t < HOLD_S + 1.0 - 1e-9)
        assert np.all(states[fresh, 2] == twin.mu[fresh]) and np.all(twin.mu[stale] != 0.0)
        assert np.all(states[stale, 2] == 0.0), states[stale, 2]
        assert HOLD_S + 0.5 < first <= HOLD_S + 0.6, first

"""The planner in-process: mu every tick inside the admissible interval, predicted Delta of
H_p + 1 values, bad odometry dropped (mu = 0 without a state), a live horizon change rebuilds
the MPC."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from node_helpers import Spinner, odometry, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray

from los_mpc_guidance.nodes.mpc_planner import MpcPlanner

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'


class Feed(Node):
    """Publishes a fixed odometry (4 m to starboard of the path) and the guidance state (Delta =
    6) at 50 Hz; records
    the planner's outputs."""

    def __init__(self, context: object) -> None:
        super().__init__('feed', context=context)
        self.bad = False
        #: every other tick publish, instead of the good odometry, a copy at this (x, y) ENU
        self.extra: tuple[float, float] | None = None
        self._n = 0
        self.odom = self.create_publisher(Odometry, 'odom', 10)
        self.state = self.create_publisher(Float64MultiArray, 'guidance/state', 10)
        self.mu: list[float] = []
        self.bounds: list[list[float]] = []
        self.pred: list[list[float]] = []
        self.status: list[dict[str, str]] = []
        self.create_subscription(Float64, 'guidance/mu', lambda m: self.mu.append(m.data), 10)
        #: [stamp, mu, low, high]: each mu with the interval of its own tick
        self.stamped: list[list[float]] = []
        self.create_subscription(Float64MultiArray, 'guidance/mu_stamped',
                                 lambda m: self.stamped.append(list(m.data)), 100)
        self.create_subscription(Float64MultiArray, 'guidance/mu_bounds',
                                 lambda m: self.bounds.append(list(m.data)), 10)
        self.create_subscription(Float64MultiArray, 'guidance/predicted_delta',
                                 lambda m: self.pred.append(list(m.data)), 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.create_timer(0.02, self._tick)

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == '/mpc_planner' and 'status' in values:  # a tick's (not an idle one)
                self.status.append(values)

    def _tick(self) -> None:
        m = odometry(self)
        if self.bad:
            m.pose.pose.orientation.w = 0.0
        self._n += 1
        if self.extra is not None and self._n % 2:
            m.pose.pose.position.x, m.pose.pose.position.y = self.extra
        self.odom.publish(m)
        # the autopilot's guidance/state: [stamp, Delta, mu applied, cross-track error]
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        self.state.publish(Float64MultiArray(data=[t, 6.0, 0.0, 4.0]))


def _planner(spinner: Spinner) -> MpcPlanner:
    return spinner.add(MpcPlanner(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)], parameter_overrides=[
        Parameter('mpc.sample_time', value=0.2), Parameter('mpc.substep', value=0.1),
        Parameter('deadline', value=0.15)]))


def test_planner_publishes_admissible_mu_every_tick(spinner: Spinner) -> None:
    planner = _planner(spinner)
    feed = spinner.add(Feed(spinner.ctx))
    wait_for(lambda: len(feed.status) >= 5 and len(feed.stamped) >= 5 and len(feed.bounds) >= 5,
             20.0, '5 planner ticks')
    # each mu inside the interval of its own tick (the stamped record pairs them; the separate
    # topics need not arrive in step at this feed)
    for _, mu, low, high, *_ in feed.stamped:  # (then the leg)
        assert low - 1e-9 <= mu <= high + 1e-9
    for b in feed.bounds:
        assert b[2] < 0.0 < b[3] and b[2] <= b[0] and b[1] <= b[3] + 1e-12
    # (a tick before the feed's first odometry has no state: its prediction is NaN)
    solved_pred = [p for p in feed.pred if not math.isnan(p[0])]
    assert all(len(p) == 14 for p in feed.pred) and solved_pred and solved_pred[0][0] == 6.0
    # 4 m off the path: shorten Delta first. The 0.15-s deadline is wall time here (no sim
    # clock): on a loaded machine a tick may end at the deadline with 0 or the best iterate,
    # which is the rule too; the solved ones say optimal.
    # So wait for a solved tick (bounded) rather than expect one among the first five: twice
    # under load the first five all ended at the deadline.
    wait_for(lambda: any(s['status'] == 'optimal' for s in feed.status), 60.0,
             'an optimal planner tick')
    statuses = [s['status'] for s in feed.status]
    assert set(statuses) <= {'optimal', 'best_feasible', 'fallback_zero'}, statuses
    wait_for(lambda: min(r[1] for r in feed.stamped) < 0.0, 60.0, 'a mu < 0 (Delta shortened)')
    # misses counted and handled, whatever their number (the machine's): a tick decided by the
    # deadline or a busy solver is counted (each status carries the counter as it was when
    # published, in whatever order statuses go out: it covers every miss status seen up to
    # it) and published the best feasible iterate or 0 (node time here is wall time, so when
    # it was published is not asserted)
    seen_misses = 0
    for d in feed.status:
        missed = 'deadline' in d['message'] or d['message'] == 'solver busy'
        if missed:
            seen_misses += 1
            assert int(d['deadline_misses']) >= seen_misses, (seen_misses, d)
            assert d['status'] in ('best_feasible', 'fallback_zero'), d
            assert d['status'] == 'best_feasible' or float(d['mu']) == 0.0, d
        elif d['message'].startswith('no fresh'):  # before the feed's first odometry
            assert d['status'] == 'fallback_zero' and float(d['mu']) == 0.0, d
        else:
            assert d['status'] in ('optimal', 'best_feasible') and int(d['iterations']) >= 1, d
    # a live change of the horizon is validated and rebuilds the MPC
    res = planner.set_parameters([Parameter('mpc.horizon', value=6)])[0]
    assert res.successful, res.reason
    wait_for(lambda: len(feed.pred) > 0 and len(feed.pred[-1]) == 7, 10.0,
             'a prediction over the new horizon')
    res = planner.set_parameters([Parameter('deadline', value=0.3)])[0]
    assert not res.successful and 'shorter than' in res.reason


def test_planner_without_good_odometry_publishes_zero(spinner: Spinner) -> None:
    planner = _planner(spinner)
    feed = spinner.add(Feed(spinner.ctx))
    feed.bad = True  # zero quaternion: every odometry message is dropped
    wait_for(lambda: len(feed.status) >= 3, 20.0, '3 planner ticks')
    assert planner.odom_dropped > 10
    assert all(mu == 0.0 for mu in feed.mu)
    assert all(s['status'] == 'fallback_zero' and s['message'] == 'no fresh odometry'
               for s in feed.status)
    # every tick was one without a state, and counted as one
    assert all(int(s['no_state_ticks']) == int(s['ticks']) >= 1 for s in feed.status), \
        [(s['ticks'], s['no_state_ticks']) for s in feed.status]


@pytest.mark.parametrize('extra', [(0.0, 996.0), (1e12, -4.0), (0.0, 1e155)])
def test_planner_drops_implausible_odometry_and_solves_from_the_good(
        spinner: Spinner, extra: tuple[float, float]) -> None:
    """Odometry 1 km away from the last fix (a jump), at 1e12 m or at 1e155 m, after every good
    one: dropped by the plausibility gate and counted; every tick's bounds are those of the good
    state (y = 4 m, Delta = 6 m), so the bad odometry was never used."""
    planner = _planner(spinner)
    feed = spinner.add(Feed(spinner.ctx))
    wait_for(lambda: len(feed.status) >= 1, 20.0, 'a first tick from good odometry')
    feed.extra = extra
    wait_for(lambda: len(feed.status) >= 5 and planner.gate.dropped > 10, 20.0,
             '5 planner ticks and bad odometry dropped')
    sset = planner._cfg.stability_set  # noqa: SLF001
    want = sset.admissible_mu(4.0, 6.0, 0.2)
    ticked = [b for b in feed.bounds]
    assert ticked and all(b[0] == pytest.approx(want.low) and b[1] == pytest.approx(want.high)
                          for b in ticked)
    rule = 'jump' if extra[1] == 996.0 else 'position'
    # every drop counted by the node and by its rule: the counters are read while the node
    # spins on its own thread, each message moving them one after the other, so they are
    # compared between two messages (bounded wait)
    wait_for(lambda: planner.odom_dropped == planner.gate.dropped == planner.gate.by_rule[rule],
             10.0, lambda: f'the drop counters to agree: node {planner.odom_dropped}, gate '
             f'{planner.gate.dropped}, {rule} {planner.gate.by_rule[rule]}')
    assert int(feed.status[-1]['odom_implausible']) > 0
    # (the deadline is wall time here: a loaded machine may end a tick at it, with 0)
    statuses = [s['status'] for s in feed.status]
    assert set(statuses) <= {'optimal', 'best_feasible', 'fallback_zero'} and 'optimal' in statuses

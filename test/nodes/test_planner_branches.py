"""The planner node's branches that a normal run does not take (README, "Planner and
deadline" and the planner's diagnostics): a tick that finds the previous solve still running
("solver busy", ``busy_ticks``), a mu that fails ``check_mu`` (``rejected_mu``, ERROR), a solver
that raises (``solver_errors``, ERROR, the next tick solves again), and ``guidance/predicted_path``
on a solved tick. The solver is made slow with the documented ``test.solve_delay_s``, and made
to return a bad mu or raise by replacing the core's ``LosMpc.solve`` in this process.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path as PathMsg
from node_helpers import Spinner, wait_for
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from test_planner import Feed

from los_mpc_guidance.core.mpc import LosMpc
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
ERROR, WARN = 2, 1


class Watch(Feed):
    """:class:`Feed` that also keeps each tick status with its level, and the predicted paths."""

    def __init__(self, context: object) -> None:
        super().__init__(context)
        self.levels: list[tuple[int, dict[str, str]]] = []
        self.paths: list[PathMsg] = []
        self.create_subscription(PathMsg, 'guidance/predicted_path', self.paths.append, 100)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._levels, 100)

    def _levels(self, m: DiagnosticArray) -> None:
        for s in m.status:
            v = {kv.key: kv.value for kv in s.values}
            if s.name == '/mpc_planner' and 'status' in v:
                lv = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                self.levels.append((lv, v))


def _planner(spinner: Spinner, **extra: Any) -> MpcPlanner:
    over = {'mpc.sample_time': 0.2, 'mpc.substep': 0.1, 'deadline': 0.15, **extra}
    return spinner.add(MpcPlanner(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)],
        parameter_overrides=[Parameter(k, value=v) for k, v in over.items()]))


def _stamped_mu(feed: Watch, i: int) -> float:
    """The mu on guidance/mu_stamped of the i-th tick status (the planner publishes both of a
    tick together, mu_stamped first, each topic in order; waited for: another subscription)."""
    wait_for(lambda: len(feed.stamped) > i, 10.0, f'guidance/mu_stamped of the tick #{i}')
    return feed.stamped[i][1]


def test_a_tick_during_a_running_solve_publishes_zero_and_counts_busy(spinner: Spinner) -> None:
    """Each SQP iteration sleeps 0.6 s (wall): the deadline (0.15 s) cuts the solve, which stops
    only after its iteration, so the next tick (0.2 s) finds it still running."""
    planner = _planner(spinner, **{'test.solve_delay_s': 0.6})
    feed = spinner.add(Watch(spinner.ctx))
    wait_for(lambda: any(v['message'] == 'solver busy' for _, v in feed.levels), 60.0,
             'a tick with the solver busy')
    i, (lv, busy) = next((i, x) for i, x in enumerate(feed.levels)
                         if x[1]['message'] == 'solver busy')
    assert busy['status'] == 'fallback_zero' and float(busy['mu']) == 0.0 and lv == WARN
    assert int(busy['busy_ticks']) >= 1 and int(busy['fallbacks']) >= 1
    assert _stamped_mu(feed, i) == 0.0
    assert planner.busy_ticks >= int(busy['busy_ticks'])
    # no prediction on such a tick: fewer paths than ticks
    assert len(feed.paths) < len(feed.levels)


def test_predicted_path_on_a_solved_tick(spinner: Spinner) -> None:
    """H_p + 1 poses in odom, from the vessel's position (0, -4) along the path (+x) at
    u_d T_s = 0.04 m spacing, at the predicted cross-track error (4 m first)."""
    _planner(spinner)
    feed = spinner.add(Watch(spinner.ctx))
    wait_for(lambda: any(v['status'] == 'optimal' for _, v in feed.levels) and feed.paths,
             60.0, 'a solved tick and its predicted path')
    p = feed.paths[-1]
    assert p.header.frame_id == 'odom' and len(p.poses) == 14
    xs = [q.pose.position.x for q in p.poses]
    ys = [q.pose.position.y for q in p.poses]
    assert xs[0] == pytest.approx(0.0, abs=1e-9) and ys[0] == pytest.approx(-4.0, abs=1e-9)
    assert all(b - a == pytest.approx(0.04, abs=1e-9) for a, b in zip(xs, xs[1:]))
    assert all(-4.0 - 1e-9 <= y < 0.0 for y in ys) and ys[-1] > ys[0]  # closing in


def test_a_mu_that_fails_check_mu_is_replaced_by_zero_with_an_error(
        spinner: Spinner, monkeypatch: pytest.MonkeyPatch) -> None:
    solve = LosMpc.solve

    def bad(self: LosMpc, *a: Any, **k: Any) -> Any:
        return dataclasses.replace(solve(self, *a, **k), mu=50.0)  # beyond Delta_bar = 10
    monkeypatch.setattr(LosMpc, 'solve', bad)
    _planner(spinner)
    feed = spinner.add(Watch(spinner.ctx))
    wait_for(lambda: any(int(v['rejected_mu']) >= 2 for _, v in feed.levels), 60.0,
             'two ticks with a rejected mu')
    rejected = [(i, lv, v) for i, (lv, v) in enumerate(feed.levels) if 'check_mu' in v['message']]
    assert rejected and all(lv == ERROR and float(v['mu']) == 0.0 for _, lv, v in rejected)
    assert all(_stamped_mu(feed, i) == 0.0 for i, _, _ in rejected)
    assert all(r[1] != 50.0 for r in feed.stamped)


def test_a_solver_that_raises_ends_its_tick_with_zero_and_the_next_tick_solves(
        spinner: Spinner, monkeypatch: pytest.MonkeyPatch) -> None:
    solve, calls = LosMpc.solve, []

    def once(self: LosMpc, *a: Any, **k: Any) -> Any:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError('qp failed on purpose')
        return solve(self, *a, **k)
    monkeypatch.setattr(LosMpc, 'solve', once)
    _planner(spinner)
    feed = spinner.add(Watch(spinner.ctx))
    wait_for(lambda: any(v['status'] == 'optimal' for _, v in feed.levels), 60.0,
             'a solved tick after the error')
    lv, err = feed.levels[0]
    assert lv == ERROR and err['status'] == 'fallback_zero' and float(err['mu']) == 0.0
    assert 'RuntimeError: qp failed on purpose' in err['message']
    assert int(err['solver_errors']) == 1 and _stamped_mu(feed, 0) == 0.0
    assert int(feed.levels[-1][1]['solver_errors']) == 1  # counted once, then solved again

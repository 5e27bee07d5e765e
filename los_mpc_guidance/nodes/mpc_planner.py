"""``mpc_planner``: the anytime MPC of mu = Delta_dot (paper eqs. 18-23), on time, every tick.

A timer on the node clock (honours ``use_sim_time``) ticks every ``mpc.sample_time`` s (T_s,
default 1 s). At each tick the planner snapshots the newest good odometry (core/frames.py), the
autopilot's Delta (``guidance/delta``) and the mu it published last, publishes the admissible
interval ``guidance/mu_bounds = [low, high, alpha lambda1, alpha lambda2]`` at that state, and
hands the solve to a worker thread (never the timer's thread). ``guidance/mu`` is published as
soon as the solve finishes or at the deadline, whichever comes first:

- the solve's mu (status ``optimal`` or ``best_feasible``) if it finished in time;
- else the best feasible iterate of the solve under way (``LosMpc.incumbent``, status
  ``best_feasible``);
- else 0.0 (``fallback_zero``; always admissible while Delta is in [Delta1, Delta2]).

If the previous solve is still running at a tick, 0.0 is published at once (counted in
``fallbacks`` and ``deadline_misses``). Every mu is checked with ``StabilitySet.check_mu`` at the
tick's state before it leaves; one that fails is replaced by 0. ``guidance/predicted_delta``
(H_p + 1 values, m) and a ``/diagnostics`` status follow every published mu.

Deadline and wall clock: ``deadline`` is in node-clock seconds. The solve's budget is compute
time, i.e. wall clock, so under ``use_sim_time`` it is scaled by the measured real-time factor
(simulated seconds per wall second over the last 60 odometry messages; the tick on the first
state waits until it is measured, and a timer tick before that uses 1):
``wall deadline = deadline / rtf``, and the solver stops iterating at 90 % of it. Wall-clock
reads serve only this budget, the real-time-factor estimate and the ``publish_delay_ms``
diagnostic; the ticks and every input's age use the node clock. The MPC state's ``mu_prev`` is
the mu this node published last (the autopilot applies it, clamped per step). A clock that
jumps back (a restarted /clock source) makes the planner forget its inputs.
``test.solve_delay_s`` (test only!) sleeps that many wall seconds before every SQP iteration so
that deadline behaviour can be tested.
"""

from __future__ import annotations

import collections
import math
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from ..core.frames import EnuPath, NedState
from ..core.guidance import GuidanceParams, StraightPath
from ..core.model import VesselModel, VesselParams
from ..core.mpc import LosMpc, MpcParams, MpcResult, MpcState, MpcStatus
from ..core.stability import StabilityParams, StabilitySet
from ..errors import InputError, ParameterError, SolverError
from .common import (ERROR, LATEST_QOS, OK, PUB_QOS, WARN, OdomCheck, diagnostic_array,
                     now_seconds, odometry_state, run_node)
from .params import (GUIDANCE, MPC, PATH, STABILITY, VESSEL, Group, Meta, NodeParameters,
                     check_theorem1, finite_nonneg, finite_positive)

NODE_NAME = 'mpc_planner'


@dataclass(frozen=True)
class PlannerSettings:
    """The planner node's own settings (s)."""

    deadline: float = 0.5
    odom_timeout: float = 1.0
    delta_timeout: float = 1.0
    odom_max_age: float = 1.0
    odom_max_future: float = 0.5
    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    tick_on_first_state: bool = True

    def __post_init__(self) -> None:
        for name in ('deadline', 'odom_timeout', 'delta_timeout', 'odom_max_age',
                     'odom_max_future'):
            finite_positive(name, getattr(self, name))


@dataclass(frozen=True)
class TestSettings:
    """Test-only knobs."""

    solve_delay_s: float = 0.0

    def __post_init__(self) -> None:
        finite_nonneg('test.solve_delay_s', self.solve_delay_s)


_M = Meta
PLANNER = Group('', PlannerSettings, {
    'deadline': _M('mu is published at most this long after a tick, s (node clock; must be '
                   'shorter than mpc.sample_time)', 0.0, 100.0),
    'odom_timeout': _M('odometry older than this at a tick: publish mu = 0, s', 0.0, 3600.0),
    'delta_timeout': _M('guidance/delta older than this at a tick: publish mu = 0, s',
                        0.0, 3600.0),
    'odom_max_age': _M('odometry stamped more than this before the node clock is dropped, s',
                       0.0, 3600.0),
    'odom_max_future': _M('odometry stamped more than this after the node clock is dropped, s',
                          0.0, 3600.0),
    'frame_id': _M('expected odometry header.frame_id', read_only=True),
    'child_frame_id': _M("expected odometry child_frame_id ('' accepts any)", read_only=True),
    'tick_on_first_state': _M('also tick as soon as the first odometry and Delta have arrived '
                              '(so a run starting at t = 0 gets its first mu at once)',
                              read_only=True),
})
TEST = Group('test', TestSettings, {
    'solve_delay_s': _M('TEST ONLY: wall seconds slept before every SQP iteration (injects '
                        'slowness to test the deadline rule); 0 in operation', 0.0, 100.0),
})


@dataclass(frozen=True)
class PlannerConfig:
    vessel: VesselParams
    guidance: GuidanceParams
    stability: StabilityParams
    mpc: MpcParams
    path: EnuPath
    settings: PlannerSettings
    test: TestSettings
    stability_set: StabilitySet

    @property
    def path_ned(self) -> StraightPath:
        return self.path.to_ned()


def _build(get: Any) -> PlannerConfig:
    vessel, guidance, stability, mpc = get(VESSEL), get(GUIDANCE), get(STABILITY), get(MPC)
    settings = get(PLANNER)
    if not settings.deadline < mpc.sample_time:
        raise ParameterError(
            f'deadline = {settings.deadline} s must be shorter than the planner period '
            f'mpc.sample_time = {mpc.sample_time} s (mu is due before the next tick)')
    return PlannerConfig(vessel, guidance, stability, mpc, get(PATH), settings, get(TEST),
                         check_theorem1(vessel, guidance, stability))


@dataclass
class _Job:
    """One tick's solve: the snapshot, and who published its mu."""

    tick: int
    t_node: float  # node clock at the tick, s
    t_wall: float  # time.monotonic() at the tick, s
    state: MpcState  # the measured state (the solve starts from it; every mu is checked at it)
    stability: StabilitySet
    sample_time: float
    deadline_wall: float
    budget_wall: float
    delay_s: float
    generation: int
    solving: bool = False
    published: bool = False
    done: threading.Event = field(default_factory=threading.Event)
    result: MpcResult | None = None


class MpcPlanner(Node):
    """Publishes the MPC's mu once per sample, on time, inside Theorem 1's constraints."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, [VESSEL, GUIDANCE, STABILITY, MPC, PATH, PLANNER,
                                             TEST], _build)
        cfg = self._params.config
        try:
            self._mpc = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc)
        except SolverError as err:
            raise ParameterError(f'mpc: {err}') from err
        self._mpc_generation = 0
        self._cfg = cfg
        self._check = self._odom_check(cfg)
        self._lock = threading.Lock()
        self._odom: tuple[NedState, float] | None = None
        self._delta: tuple[float, float] | None = None
        self._rate_window: collections.deque[tuple[float, float]] = collections.deque(maxlen=60)
        self._mu_prev = 0.0
        self._job: _Job | None = None
        self._last_tick_time = -math.inf
        self.ticks = 0
        self.deadline_misses = 0
        self.fallbacks = 0
        self.busy_ticks = 0
        self.no_state_ticks = 0
        self.odom_dropped = 0
        self.rejected = 0
        self.last_status = ''
        self._solve_q: queue.Queue[_Job | None] = queue.Queue()
        self._watch_q: queue.Queue[_Job | None] = queue.Queue()

        self._pub_mu = self.create_publisher(Float64, 'guidance/mu', PUB_QOS)
        self._pub_pred = self.create_publisher(Float64MultiArray, 'guidance/predicted_delta',
                                               PUB_QOS)
        self._pub_bounds = self.create_publisher(Float64MultiArray, 'guidance/mu_bounds', PUB_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUB_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, LATEST_QOS)
        self.create_subscription(Float64, 'guidance/delta', self._on_delta, LATEST_QOS)
        self._solver = threading.Thread(target=self._solver_loop, name='mpc_solver', daemon=True)
        self._watchdog = threading.Thread(target=self._watch_loop, name='mpc_deadline',
                                          daemon=True)
        self._solver.start()
        self._watchdog.start()
        self._timer = self.create_timer(cfg.mpc.sample_time, self._tick)
        self.get_logger().info(
            f'MPC: T_s = {cfg.mpc.sample_time} s, H_p = {cfg.mpc.horizon}, deadline '
            f'{cfg.settings.deadline} s' + (f', TEST solve delay {cfg.test.solve_delay_s} s per '
                                            'iteration' if cfg.test.solve_delay_s else ''))

    @staticmethod
    def _odom_check(cfg: PlannerConfig) -> OdomCheck:
        s = cfg.settings
        return OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future)

    # --- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            self._odom = odometry_state(msg, now_seconds(self), self._check)
        except InputError as err:
            self.odom_dropped += 1
            self.get_logger().warning(f'dropped odometry: {err}', throttle_duration_sec=2.0)
            return
        w = self._rate_window
        if w and self._odom[1] <= w[-1][0]:  # time stood still (a held start) or went back
            w.clear()
        w.append((self._odom[1], time.monotonic()))
        self._maybe_first_tick()

    def _on_delta(self, msg: Float64) -> None:
        if math.isfinite(msg.data):
            self._delta = (float(msg.data), now_seconds(self))
            self._maybe_first_tick()

    def _maybe_first_tick(self) -> None:
        if (self.ticks == 0 and self._cfg.settings.tick_on_first_state
                and self._odom is not None and self._delta is not None
                and self.real_time_factor() is not None):
            self._tick()

    def real_time_factor(self) -> float | None:
        """Simulated seconds per wall second over the recent odometry (at least 0.06 s of
        simulated time, else None: unknown); 1 without ``use_sim_time``."""
        if not self.get_parameter('use_sim_time').value:
            return 1.0
        if len(self._rate_window) < 3:
            return None
        (s0, w0), (s1, w1) = self._rate_window[0], self._rate_window[-1]
        if s1 - s0 < 0.06 or w1 - w0 <= 0.0:
            return None
        return min(max((s1 - s0) / (w1 - w0), 1e-3), 1e4)

    # --- the tick --------------------------------------------------------------------------
    def _tick(self) -> None:
        t_wall = time.monotonic()
        now = now_seconds(self)
        if self._params.generation != self._mpc_generation:
            self._cfg = self._params.config
            self._check = self._odom_check(self._cfg)
        cfg = self._cfg
        s = cfg.settings
        if now < self._last_tick_time:  # a new time base (the /clock source restarted)
            self.get_logger().warning('the clock jumped back: forgetting odometry and Delta')
            self._odom = self._delta = None
            self._rate_window.clear()
            self._mu_prev = 0.0
        self._last_tick_time = now
        with self._lock:
            self.ticks += 1
            tick = self.ticks
        odom, delta = self._odom, self._delta
        if odom is None or now - odom[1] > s.odom_timeout or delta is None \
                or now - delta[1] > s.delta_timeout:
            why = ('no fresh odometry' if odom is None or now - odom[1] > s.odom_timeout
                   else 'no fresh guidance/delta')
            with self._lock:
                self.no_state_ticks += 1
                self.fallbacks += 1
            self.get_logger().warning(f'{why}: publishing mu = 0', throttle_duration_sec=5.0)
            self._publish_mu(None, 0.0, MpcStatus.FALLBACK_ZERO, why, t_wall, now, None, 0, 0.0,
                             np.full(cfg.mpc.horizon + 1, delta[0] if delta else math.nan))
            return
        st, path = odom[0], cfg.path_ned
        _, y = path.errors(st.x, st.y)
        state = MpcState(cross_track=y, psi_rel=path.relative_heading(st.psi), u=st.u, v=st.v,
                         r=st.r, delta=delta[0], mu_prev=self._mu_prev)
        sset = cfg.stability_set
        iv = sset.admissible_mu(y, delta[0], cfg.mpc.sample_time)
        a = sset.params.alpha
        self._pub_bounds.publish(Float64MultiArray(
            data=[float(iv.low), float(iv.high), a * iv.lambda1, a * iv.lambda2]))
        rtf = self.real_time_factor() or 1.0  # unknown (no odometry yet): wall = node time
        deadline_wall = s.deadline / rtf
        job = _Job(tick=tick, t_node=now, t_wall=t_wall, state=state, stability=sset,
                   sample_time=cfg.mpc.sample_time, deadline_wall=deadline_wall,
                   budget_wall=0.9 * deadline_wall, delay_s=cfg.test.solve_delay_s,
                   generation=self._params.generation)
        prev = self._job
        if prev is not None and not prev.done.is_set():
            with self._lock:
                self.busy_ticks += 1
                self.fallbacks += 1
                self.deadline_misses += 1
            self.get_logger().warning(
                f'tick {tick}: the previous solve (tick {prev.tick}) is still running: mu = 0',
                throttle_duration_sec=5.0)
            self._publish_mu(job, 0.0, MpcStatus.FALLBACK_ZERO, 'solver busy', t_wall, now, None,
                             0, 0.0, np.full(cfg.mpc.horizon + 1, delta[0]), count=False)
            return
        self._job = job
        self._solve_q.put(job)
        self._watch_q.put(job)

    # --- worker threads --------------------------------------------------------------------
    def _solver_loop(self) -> None:
        while True:
            job = self._solve_q.get()
            if job is None:
                return
            try:
                if job.generation != self._mpc_generation:
                    cfg = self._params.config
                    self._mpc = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability,
                                       cfg.mpc)
                    self._mpc_generation = job.generation

                def hook(k: int, job: _Job = job) -> None:
                    job.solving = True
                    if job.delay_s > 0.0:
                        time.sleep(job.delay_s)

                job.result = self._mpc.solve(job.state, budget_s=job.budget_wall,
                                             clock=time.perf_counter, iteration_hook=hook)
            except SolverError as err:
                self.get_logger().error(f'solve failed: {err}')
                job.result = None
            job.done.set()
            self._finish(job, from_solver=True)

    def _watch_loop(self) -> None:
        while True:
            job = self._watch_q.get()
            if job is None:
                return
            remaining = job.deadline_wall - (time.monotonic() - job.t_wall)
            job.done.wait(max(0.0, remaining))
            self._finish(job, from_solver=False)

    def _finish(self, job: _Job, from_solver: bool) -> None:
        with self._lock:
            if job.published:
                return
            job.published = True
        res = job.result
        n = self._cfg.mpc.horizon
        if res is not None and job.done.is_set():
            late = res.deadline_hit
            mu, status, msg = res.mu, res.status, res.message
            pred, iters, solve_s = res.predicted_delta, res.iterations, res.solve_time_s
        else:  # the deadline came first: best feasible iterate so far, else zero
            late = True
            inc = self._mpc.incumbent if job.solving else None
            if inc is not None and math.isfinite(inc[1]):
                mu, status = inc[0], MpcStatus.BEST_FEASIBLE
                msg = 'deadline: best feasible iterate so far'
            else:
                mu, status, msg = 0.0, MpcStatus.FALLBACK_ZERO, 'deadline: no feasible iterate yet'
            pred = job.state.delta + job.sample_time * mu * np.arange(n + 1, dtype=float)
            iters, solve_s = -1, time.monotonic() - job.t_wall
        with self._lock:
            if late:
                self.deadline_misses += 1
        self._publish_mu(job, mu, status, msg, job.t_wall, job.t_node, job.stability, iters,
                         solve_s, np.asarray(pred, dtype=float))

    # --- output ----------------------------------------------------------------------------
    def _publish_mu(self, job: _Job | None, mu: float, status: MpcStatus, message: str,
                    t_wall: float, t_node: float, sset: StabilitySet | None, iterations: int,
                    solve_s: float, predicted: np.ndarray, count: bool = True) -> None:
        if sset is not None and job is not None and not sset.check_mu(
                job.state.cross_track, job.state.delta, mu, job.sample_time):
            with self._lock:
                self.rejected += 1
            self.get_logger().error(f'mu = {mu} fails the stability check at the tick state: '
                                    'publishing 0')
            mu, status, message = 0.0, MpcStatus.FALLBACK_ZERO, 'mu failed check_mu: 0'
            predicted = np.full(len(predicted), job.state.delta)
        self._pub_mu.publish(Float64(data=float(mu)))
        self._mu_prev = float(mu)
        delay_ms = (time.monotonic() - t_wall) * 1e3
        self._pub_pred.publish(Float64MultiArray(data=[float(x) for x in predicted]))
        with self._lock:
            if status is MpcStatus.FALLBACK_ZERO and count and job is not None:
                self.fallbacks += 1
            self.last_status = status.value
            values: list[tuple[str, object]] = [
                ('status', status.value), ('mu', float(mu)), ('solve_time_ms', solve_s * 1e3),
                ('iterations', iterations), ('deadline_misses', self.deadline_misses),
                ('fallbacks', self.fallbacks), ('ticks', self.ticks),
                ('publish_delay_ms', delay_ms),
                ('deadline_ms', (job.deadline_wall if job else self._cfg.settings.deadline) * 1e3),
                ('busy_ticks', self.busy_ticks), ('no_state_ticks', self.no_state_ticks),
                ('odom_dropped', self.odom_dropped), ('rejected_mu', self.rejected),
                ('tick_time', t_node), ('message', message)]
        if message.startswith('mu failed check_mu'):
            level = ERROR  # never expected: the solver's own check should have caught it
        elif status is MpcStatus.OPTIMAL or (status is MpcStatus.BEST_FEASIBLE
                                             and 'deadline' not in message):
            level = OK
        else:
            level = WARN  # deadline hit, solver busy, no state, or no feasible iterate
        self._diag_pub.publish(diagnostic_array(self, t_node, level, message, values))

    def destroy_node(self) -> None:
        """Stop the worker threads (bounded joins), then destroy the node."""
        self._solve_q.put(None)
        self._watch_q.put(None)
        self._watchdog.join(timeout=2.0)
        self._solver.join(timeout=2.0 + 10.0 * self._cfg.test.solve_delay_s)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(MpcPlanner, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

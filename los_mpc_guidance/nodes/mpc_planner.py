"""``mpc_planner``: the anytime MPC of mu = Delta_dot (paper eqs. 18-23), a thin node.

Per tick the core's :class:`~los_mpc_guidance.core.planner.Planner` builds the request from the
newest good odometry and the autopilot's ``guidance/state`` (Delta and the mu applied, stamped),
or a ``fallback_zero`` when an input is missing or stale; the core's
:class:`~los_mpc_guidance.core.planner.AnytimeMpc` solves it. This node publishes, per tick:
``guidance/mu_bounds`` ``[low, high, alpha lambda1, alpha lambda2]`` at the tick's state (when the
tick starts), then ``guidance/mu`` (m/s), ``guidance/mu_stamped`` ``[stamp, mu, low, high, leg]``,
``guidance/predicted_delta`` (H_p + 1 values, m), ``guidance/predicted_path`` (``nav_msgs/Path``
in ``odom``: the predicted y over the horizon on the active leg, advancing u_d T_s per sample
from the vessel's projection; not published when the tick has no prediction, e.g. mu = 0 for
want of an input) and a ``/diagnostics`` status.

Routes: the planner follows the leg the autopilot follows: ``guidance/state`` carries the leg,
its line and the ILOS integral state (a 4-element record is taken as one on the ``path.*``
line). A record with ``switched`` set (a leg switch, a new route), or another leg line than the
last, makes a tick at once, outside the T_s grid (the grid goes on); in lockstep the autopilot
waits for that tick's mu (the plant waits for the autopilot's commands, so the handshake needs
no change) and the run still equals its headless twin, which solves at the switch instant too.

Free-running (default): a timer on the node clock (``use_sim_time`` honoured) ticks every
``mpc.sample_time``; the solve runs on a worker thread (never the timer's), and a one-shot timer
``deadline`` s of node time after the tick is the deadline: if the solve has not returned, the
mu published is :meth:`AnytimeMpc.cut`'s (the best feasible iterate so far, else 0) and the solve
stops at its next iteration - one deadline mechanism. If the previous solve still runs at a tick,
0 is published at once. Lockstep (``lockstep.enabled``): a tick on each odometry stamped at a
multiple of ``mpc.sample_time`` once ``guidance/state`` of the same stamp is there, solved to the
end (no deadline: the plant waits), so a run is deterministic.

Every mu passes ``check_mu`` at the tick's state before it leaves (the core's final gate).
``test.solve_delay_s`` (test only) sleeps that many wall seconds before every SQP iteration.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as NavPath
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core.controller import GuidanceSnapshot
from ..core.frames import EnuPath, NedState
from ..core.guidance import GuidanceParams, StraightPath
from ..core.lockstep import on_grid
from ..core.model import VesselModel, VesselParams
from ..core.mpc import LosMpc, MpcParams, MpcResult, MpcStatus
from ..core.plausibility import OdometryGate, PlausibilityParams
from ..core.planner import AnytimeMpc, Planner, PlannerTimeouts, PlanRequest, zero_result
from ..core.rules import require_bool
from ..core.stability import StabilityParams, StabilitySet
from ..errors import InputError, ParameterError, SolverError
from .common import (ERROR, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK, PUB_QOS, WARN,
                     OdomCheck, Outputs, Readiness,
                     DiagnosticsWatch, Seconds, Trust,
                     diagnostic_array, now_seconds, odometry_state, path_msg, run_node,
                     stamp_seconds, stamped_record)
from .params import (GUIDANCE, LOCKSTEP, MPC, PATH, PLAUSIBILITY, STABILITY, TRUSTED, VESSEL,
                     Group, LockstepParams, Meta, NodeParameters, TrustedParams,
                     check_plausibility, check_theorem1, finite_nonneg, finite_positive)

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
        require_bool('tick_on_first_state', self.tick_on_first_state)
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
    'delta_timeout': _M('guidance/state (Delta) older than this at a tick: publish mu = 0, s',
                        0.0, 3600.0),
    'odom_max_age': _M('odometry stamped more than this before the node clock is dropped, s',
                       0.0, 3600.0),
    'odom_max_future': _M('odometry stamped more than this after the node clock is dropped, s '
                          '(free-running; in lockstep the step odometry is paired by its stamp)',
                          0.0, 3600.0),
    'frame_id': _M('expected odometry header.frame_id', read_only=True),
    'child_frame_id': _M("expected odometry child_frame_id ('' accepts any)", read_only=True),
    'tick_on_first_state': _M('also tick as soon as the first odometry and Delta have arrived '
                              '(so a run starting at t = 0 gets its first mu at once)',
                              read_only=True),
})
TEST = Group('test', TestSettings, {
    'solve_delay_s': _M('TEST ONLY: wall seconds slept before every SQP iteration (injects '
                        'slowness to test the deadline rule); 0 in operation; read-only, so a '
                        'running planner cannot be slowed down', 0.0, 100.0, read_only=True),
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
    lockstep: LockstepParams
    plausibility: PlausibilityParams
    stability_set: StabilitySet
    trusted: TrustedParams = TrustedParams()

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
    lockstep = get(LOCKSTEP)
    if lockstep.enabled and abs(lockstep.mu_period - mpc.sample_time) > 1e-9:
        raise ParameterError(
            f'lockstep.mu_period = {lockstep.mu_period} s must equal mpc.sample_time = '
            f'{mpc.sample_time} s (the autopilot and plant wait for the planner at its period)')
    plausibility = get(PLAUSIBILITY)
    path = get(PATH)
    check_plausibility(vessel, plausibility, path)
    return PlannerConfig(vessel, guidance, stability, mpc, path, settings, get(TEST),
                         lockstep, plausibility, check_theorem1(vessel, guidance, stability),
                         get(TRUSTED))


@dataclass
class _Job:
    """One tick's solve on the worker thread."""

    req: PlanRequest
    anytime: AnytimeMpc
    t_wall: float  # time.monotonic() at the tick
    delay_s: float
    done: threading.Event = field(default_factory=threading.Event)


class MpcPlanner(Node):
    """Publishes the MPC's mu once per sample, on time, inside Theorem 1's constraints."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, [VESSEL, GUIDANCE, STABILITY, MPC, PATH, PLANNER,
                                             TEST, LOCKSTEP, PLAUSIBILITY, TRUSTED], _build,
                                      cli_args=kwargs.get('cli_args'))
        cfg = self._cfg = self._params.config
        self._generation = 0
        self._anytime = self._build_mpc(cfg)
        self._planner = self._build_planner(cfg)
        self._check = self._odom_check(cfg)
        self.gate = OdometryGate(cfg.plausibility)
        self._lockstep = cfg.lockstep.enabled
        self._lock = threading.Lock()
        self._odom: tuple[NedState, float] | None = None
        self._snap: GuidanceSnapshot | None = None
        #: the active leg's line of the newest guidance/state (None: a 4-element record)
        self._leg_path: StraightPath | None = None
        self.state_dropped = 0
        self.switch_ticks = 0
        #: per request tick: (leg line, along-track at the tick, y_int) for the predicted path
        self._geom: dict[int, tuple[StraightPath, float, float]] = {}
        self._job: _Job | None = None
        self._last_tick_time = -math.inf
        self._last_lockstep_stamp = -math.inf
        self.deadline_misses = 0
        self.fallbacks = 0
        self.busy_ticks = 0
        self.odom_dropped = 0
        #: lockstep: (stamp s, why) of the last odometry dropped; steps answered without one
        self._refused: tuple[float, str] | None = None
        self.refused_steps = 0
        self.last_status = ''
        self._solve_q: queue.Queue[_Job | None] = queue.Queue()

        self.out = Outputs(self, LOCKSTEP_PUB_QOS if self._lockstep else PUB_QOS)
        for topic, typ in ((c.MU, Float64), (c.MU_STAMPED, Float64MultiArray),
                           (c.PREDICTED_DELTA, Float64MultiArray),
                           (c.MU_BOUNDS, Float64MultiArray), (c.DIAGNOSTICS, DiagnosticArray),
                           (c.PREDICTED_PATH, NavPath)):
            self.out.add(topic, typ)
        qos = LOCKSTEP_QOS if self._lockstep else LATEST_QOS
        self.trust = Trust(self)
        self.trust.clock(cfg.trusted.plant, self._lockstep)  # (first: Trust.clock)
        odom_sub = self.trust.subscribe(Odometry, c.ODOM, self._on_odom, qos, cfg.trusted.plant)
        state_sub = self.trust.subscribe(Float64MultiArray, c.GUIDANCE_STATE, self._on_state,
                                         qos, cfg.trusted.autopilot)
        self.ready = Readiness(self, [odom_sub, state_sub],
                               [self.out.publisher(c.MU_STAMPED if self._lockstep else c.MU)],
                               self.trust)
        self._solver = threading.Thread(target=self._solver_loop, name='mpc_solver', daemon=True)
        self._solver.start()
        self._timer = None if self._lockstep else self.create_timer(cfg.mpc.sample_time,
                                                                    self._tick)
        self._deadline_timer: Any = None
        #: a status also without ticks (no inputs, a lockstep wait, the clock held at 0)
        self.diag_watch = DiagnosticsWatch(self, cfg.mpc.sample_time, self._idle_diagnostics)
        self.get_logger().info(
            f'MPC: T_s = {cfg.mpc.sample_time} s, H_p = {cfg.mpc.horizon}, '
            + ('lockstep (solved to the end at every sample)' if self._lockstep else
               f'deadline {cfg.settings.deadline} s')
            + (f', TEST solve delay {cfg.test.solve_delay_s} s per iteration'
               if cfg.test.solve_delay_s else ''))

    # --- configuration -----------------------------------------------------------------------
    @staticmethod
    def _build_mpc(cfg: PlannerConfig) -> AnytimeMpc:
        try:
            return AnytimeMpc(LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability,
                                     cfg.mpc))
        except SolverError as err:
            raise ParameterError(f'mpc: {err}') from err

    @staticmethod
    def _build_planner(cfg: PlannerConfig) -> Planner:
        s = cfg.settings
        return Planner(cfg.stability_set, cfg.path_ned, cfg.mpc.sample_time, cfg.mpc.horizon,
                       PlannerTimeouts(s.odom_timeout, s.delta_timeout), guidance=cfg.guidance)

    @staticmethod
    def _odom_check(cfg: PlannerConfig) -> OdomCheck:
        s = cfg.settings
        return OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future,
                         paired_by_stamp=cfg.lockstep.enabled)

    def _maybe_reconfigure(self) -> None:
        """A live parameter change: new planner and checks now; a new solver (built here, on
        the timer's thread, between ticks) when an MPC setting changed."""
        if self._params.generation == self._generation:
            return
        self._generation = self._params.generation
        old, cfg = self._cfg, self._params.config
        self._cfg = cfg
        ticks = self._planner.ticks
        self._planner = self._build_planner(cfg)
        self._planner.ticks = ticks
        self._check = self._odom_check(cfg)
        self.gate.params = cfg.plausibility
        if (old.mpc, old.vessel, old.guidance, old.stability) != (cfg.mpc, cfg.vessel,
                                                                  cfg.guidance, cfg.stability):
            self._anytime = self._build_mpc(cfg)

    @property
    def ticks(self) -> int:
        return self._planner.ticks

    # --- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            self._odom = odometry_state(msg, now_seconds(self), self._check, self.gate)
        except InputError as err:
            self.odom_dropped += 1
            self.get_logger().warning(f'dropped odometry: {err}', throttle_duration_sec=2.0)
            if self._lockstep:  # the step is still answered (_maybe_lockstep_tick)
                self._refused = (stamp_seconds(msg.header.stamp), str(err))
                self._maybe_lockstep_tick()
            return
        self._after_input()

    def _on_state(self, msg: Float64MultiArray) -> None:
        d = msg.data
        if len(d) < 4 or not all(math.isfinite(v) for v in d[:3]):
            return
        n = len(c.LAYOUTS[c.GUIDANCE_STATE])
        if len(d) >= n:
            leg, switched, y_int, x0, y0, course = (float(v) for v in d[4:n])
            if not (all(math.isfinite(v) for v in d[4:n]) and leg >= 0.0 and leg == int(leg)
                    and abs(x0) <= 1e150 and abs(y0) <= 1e150 and abs(course) <= 1e3):
                self.state_dropped += 1
                return
            line = StraightPath(x0, y0, course)
            snap = GuidanceSnapshot(float(d[0]), float(d[1]), float(d[2]), float(d[3]),
                                    int(leg), switched != 0.0, y_int)
        else:
            line, snap = None, GuidanceSnapshot(float(d[0]), float(d[1]), float(d[2]),
                                                float(d[3]))
        new_leg = snap.switched or (line != self._leg_path and self._snap is not None)
        self._snap, self._leg_path = snap, line
        self._after_input(new_leg)

    def _after_input(self, new_leg: bool = False) -> None:
        if self._lockstep:
            self._maybe_lockstep_tick()
        elif (self.ticks == 0 and self._cfg.settings.tick_on_first_state
              and self._odom is not None and self._snap is not None):
            self._tick()
        elif new_leg and self.ticks > 0 and self._odom is not None:
            self.switch_ticks += 1
            self._tick(switch=True)  # mu for the new leg now, not at the next sample

    def _maybe_lockstep_tick(self) -> None:
        odom, snap = self._odom, self._snap
        refused = self._refused
        if refused is not None and snap is not None and c.same_stamp(refused[0], snap.stamp):
            self._answer_refused_step(refused[0], refused[1], snap)
            return
        if odom is None or snap is None or not c.same_stamp(odom[1], snap.stamp):
            return
        t = odom[1]
        if not self._answers(t, snap):
            return
        if not on_grid(t, self._cfg.mpc.sample_time):
            self.switch_ticks += 1
        self._last_lockstep_stamp = t
        self._maybe_reconfigure()
        req = self._request(t, odom, snap)
        if isinstance(req, MpcResult):
            self.fallbacks += 1
            self._publish(None, req, t, time.monotonic(), snap.delta)
            return
        self._publish_bounds(req)
        res = self._anytime.solve(req)
        assert res is not None
        self._publish(req, res, t, time.monotonic(), req.state.delta)

    def _answers(self, t: float, snap: GuidanceSnapshot) -> bool:
        """Lockstep: whether the step ``t`` is one this planner answers, once: a planner
        instant (a whole multiple of T_s) or a leg switch."""
        return ((on_grid(t, self._cfg.mpc.sample_time) or snap.switched)
                and not c.same_stamp(t, self._last_lockstep_stamp))

    def _answer_refused_step(self, t: float, why: str, snap: GuidanceSnapshot) -> None:
        """Lockstep: the odometry of the step ``t`` was dropped (``why``). A planner instant
        (or a leg switch) is still answered, with mu = 0 (the fallback for a missing input):
        unanswered, the autopilot would wait for its mu and the plant's watchdog would cut the
        run naming the autopilot. The run then differs from its headless twin, which the twin
        check reports; the planner's log and diagnostics (``refused_steps``) say why."""
        if not self._answers(t, snap):
            return
        self._last_lockstep_stamp = t
        self.refused_steps += 1
        self.fallbacks += 1
        msg = f'lockstep: the odometry of t = {t:.2f} s was dropped ({why}): mu = 0 for it'
        self.get_logger().error(msg)
        self._publish(None, zero_result(snap.delta, self._cfg.mpc.horizon, msg), t,
                      time.monotonic(), snap.delta)

    def _request(self, now: float, odom: tuple[NedState, float] | None,
                 snap: GuidanceSnapshot | None) -> PlanRequest | MpcResult:
        """The core's request on the leg the autopilot reported; keeps the leg geometry of the
        tick for its predicted path."""
        line = self._leg_path
        req = self._planner.request(now, odom, snap, leg_path=line)
        if isinstance(req, PlanRequest) and odom is not None and snap is not None:
            path = line if line is not None else self._cfg.path_ned
            along = path.errors(odom[0].x, odom[0].y)[0]
            y_int = snap.y_int if self._cfg.guidance.mode == 'ilos' else 0.0
            self._geom[req.tick] = (path, along, y_int)
            while len(self._geom) > 8:
                self._geom.pop(next(iter(self._geom)))
        return req

    # --- the free-running tick ---------------------------------------------------------------
    def _tick(self, switch: bool = False) -> None:
        t_wall = time.monotonic()
        now = now_seconds(self)
        self._maybe_reconfigure()
        if now < self._last_tick_time:  # a new time base (the /clock source restarted)
            self.get_logger().warning('the clock jumped back: forgetting odometry and Delta')
            self._odom = self._snap = None
            self.gate.forget()
        if not switch:
            self._last_tick_time = now
        req = self._request(now, self._odom, self._snap)
        if isinstance(req, MpcResult):
            self.fallbacks += 1
            self.get_logger().warning(f'{req.message}: publishing mu = 0',
                                      throttle_duration_sec=5.0)
            self._publish(None, req, now, t_wall, req.predicted_delta[0])
            return
        self._publish_bounds(req)
        prev = self._job
        if prev is not None and not prev.done.is_set():
            self.busy_ticks += 1
            self.fallbacks += 1
            self.deadline_misses += 1
            self.get_logger().warning(
                f'tick {req.tick}: the previous solve (tick {prev.req.tick}) is still running: '
                'mu = 0', throttle_duration_sec=5.0)
            res = zero_result(req.state.delta, self._cfg.mpc.horizon, 'solver busy')
            self._publish(req, res, now, t_wall, req.state.delta, count=False)
            return
        job = _Job(req, self._anytime, t_wall, self._cfg.test.solve_delay_s)
        self._job = job
        # from here the deadline owns the tick if it comes first, even if the worker thread has
        # not started the solve yet (a loaded machine)
        job.anytime.begin(req)
        if self._deadline_timer is not None:
            self.destroy_timer(self._deadline_timer)
        self._deadline_timer = self.create_timer(self._cfg.settings.deadline,
                                                 lambda job=job: self._on_deadline(job))
        self._solve_q.put(job)

    def _on_deadline(self, job: _Job) -> None:
        if self._deadline_timer is not None:
            self.destroy_timer(self._deadline_timer)
            self._deadline_timer = None
        res = job.anytime.cut(job.req, time.monotonic() - job.t_wall)
        if res is not None:  # the solve had not returned: publish its incumbent (or 0)
            self.deadline_misses += 1
            self._publish(job.req, res, job.req.stamp, job.t_wall, job.req.state.delta)

    def _solver_loop(self) -> None:
        while True:
            job = self._solve_q.get()
            if job is None:
                return

            def hook(_k: int, job: _Job = job) -> None:
                if job.delay_s > 0.0:
                    time.sleep(job.delay_s)
            res = job.anytime.solve(job.req, iteration_hook=hook)
            job.done.set()
            if res is not None:
                if res.deadline_hit:
                    self.deadline_misses += 1
                try:
                    self._publish(job.req, res, job.req.stamp, job.t_wall, job.req.state.delta)
                except Exception:  # noqa: BLE001 - Ctrl-C mid-solve: the context is gone
                    if self.context.ok():
                        raise
                    return

    # --- output ----------------------------------------------------------------------------
    def _publish_bounds(self, req: PlanRequest) -> None:
        b, a = req.bounds, self._cfg.stability_set.params.alpha
        self.out.publish(c.MU_BOUNDS, Float64MultiArray(
            data=[float(b.low), float(b.high), a * b.lambda1, a * b.lambda2]))

    def _publish(self, req: PlanRequest | None, res: MpcResult, t_node: float, t_wall: float,
                 delta: float, count: bool = True) -> None:
        mu = float(res.mu)
        with self._lock:
            self.out.publish(c.MU, Float64(data=mu))
            low, high = (req.bounds.low, req.bounds.high) if req is not None else (0.0, 0.0)
            snap = self._snap
            leg = req.leg if req is not None else (snap.leg if snap is not None else 0)
            self.out.publish(c.MU_STAMPED, stamped_record(c.MU_STAMPED,
                                                          (t_node, mu, low, high, float(leg))))
            pred = np.asarray(res.predicted_delta, dtype=float)
            if not np.all(np.isfinite(pred)):
                pred = np.full(self._cfg.mpc.horizon + 1, delta)
            self.out.publish(c.PREDICTED_DELTA, Float64MultiArray(data=[float(x) for x in pred]))
            geom = self._geom.pop(req.tick, None) if req is not None else None
            if geom is not None:
                self._publish_predicted_path(res, geom, t_node)
            delay_ms = (time.monotonic() - t_wall) * 1e3
            node_delay_ms = (now_seconds(self) - t_node) * 1e3
            # this status's own tick (the counter may have moved on: the next tick's request
            # runs on the timer's thread while a solve of the previous one is published here)
            tick = req.tick if req is not None else self.ticks
            if res.status is MpcStatus.FALLBACK_ZERO and count and req is not None:
                self.fallbacks += 1
            self.last_status = res.status.value
            foreign = self.trust.problems()
            if res.rejected or res.error or foreign:
                level = ERROR
                if res.rejected or res.error:
                    self.get_logger().error(res.message)
            elif res.status is MpcStatus.OPTIMAL or (res.status is MpcStatus.BEST_FEASIBLE
                                                     and not res.deadline_hit):
                level = OK
            else:
                level = WARN  # deadline hit, solver busy, no state, or no feasible iterate
            values: list[tuple[str, object]] = [
                ('status', res.status.value), ('mu', mu),
                ('solve_time_ms', res.solve_time_s * 1e3), ('iterations', res.iterations),
                ('deadline_misses', self.deadline_misses), ('fallbacks', self.fallbacks),
                ('ticks', tick), ('publish_delay_ms', delay_ms),
                ('publish_delay_node_ms', node_delay_ms),
                ('deadline_ms', self._cfg.settings.deadline * 1e3),
                ('busy_ticks', self.busy_ticks),
                ('no_state_ticks', self._planner.no_state_ticks),
                ('odom_dropped', self.odom_dropped),
                ('odom_implausible', self.gate.dropped),
                ('refused_steps', self.refused_steps),
                ('leg', leg), ('switch_ticks', self.switch_ticks),
                ('state_dropped', self.state_dropped),
                ('rejected_mu', self._anytime.rejected),
                ('solver_errors', self._anytime.solver_errors),
                ('tick_time', Seconds(t_node)), ('message', res.message)]
            values += self.trust.values()
            values += self.out.counters()
            self.out.publish(c.DIAGNOSTICS, diagnostic_array(
                self, t_node, level, '; '.join(foreign + [res.message]), values))
            self.diag_watch.sent()

    def _publish_predicted_path(self, res: MpcResult,
                                geom: tuple[StraightPath, float, float], t_node: float) -> None:
        """The predicted trajectory: y_k of the MPC's prediction (13)-(18) at along-track
        ``along_0 + k u_d T_s`` on the tick's leg (ILOS: y_k = e_k - sigma y_int, the integral
        held over the horizon as in the prediction), in ``odom``."""
        y = np.asarray(res.predicted_y, dtype=float)
        if y.size == 0 or not np.all(np.isfinite(y)):
            return  # no prediction this tick (a fallback, a deadline cut)
        path, along0, y_int = geom
        g = self._cfg.guidance
        step = g.u_d * self._cfg.mpc.sample_time
        off = g.ilos_gain * y_int if g.mode == 'ilos' else 0.0
        pts = [path.point(along0 + k * step, float(yk) - off) for k, yk in enumerate(y)]
        self.out.publish(c.PREDICTED_PATH, path_msg(pts, t_node, self._cfg.settings.frame_id))

    def _idle_diagnostics(self) -> None:
        """The steady fallback: no tick for 1.25 periods of wall time - say what is missing.
        Not a tick's status: no ``status``, ``tick_time`` or ``message`` keys (readers of the
        planner's ticks go by them), ``idle`` says why instead."""
        missing = [n for n, v in (('odometry', self._odom), ('guidance/state', self._snap))
                   if v is None]
        text = ('no tick: waiting for ' + ', '.join(missing) if missing else
                'no tick: waiting for the next sample' + (' (lockstep)' if self._lockstep else ''))
        foreign = self.trust.problems()
        level = ERROR if foreign else WARN
        with self._lock:
            values: list[tuple[str, object]] = [
                ('idle', text), ('ticks', self.ticks), ('fallbacks', self.fallbacks),
                ('deadline_misses', self.deadline_misses), ('odom_dropped', self.odom_dropped),
                ('odom_implausible', self.gate.dropped)]
            values += self.trust.values()
            values += self.out.counters()
            self.out.publish(c.DIAGNOSTICS, diagnostic_array(
                self, now_seconds(self), level, '; '.join(foreign + [text]), values))
            self.diag_watch.sent()

    def destroy_node(self) -> None:
        """Stop the worker thread (bounded join), then destroy the node."""
        self._solve_q.put(None)
        job = self._job
        if job is not None:
            job.anytime.cut(job.req, 0.0)  # a solve under way stops at its next iteration
        self._solver.join(timeout=2.0 + 2.0 * self._cfg.test.solve_delay_s)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(MpcPlanner, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

"""``mpc_planner``: the anytime MPC of mu = Delta_dot (paper eqs. 18-23), a thin node.

What happens at each input and tick is the core's
:class:`~los_mpc_guidance.core.tick_policy.TickPolicy` (the on-grid test, once per stamp, the
clock-jump rule, a refused lockstep step answered with mu = 0, the busy and fallback rules);
the request is the core's :class:`~los_mpc_guidance.core.planner.Planner`'s, the solve the
core's :class:`~los_mpc_guidance.core.planner.AnytimeMpc` (the MPC on its ``mpc_backend``,
``buffered`` by default). Per tick this node publishes ``guidance/mu_bounds`` ``[low, high,
alpha lambda1, alpha lambda2]`` (when the tick starts), then ``guidance/mu`` (m/s),
``guidance/mu_stamped`` ``[stamp, mu, low, high, leg]``, ``guidance/tick`` (the tick's status,
solve time, iterations, mu and bounds as data, :mod:`los_mpc_guidance.contract`),
``guidance/predicted_delta`` (H_p + 1 values, m), ``guidance/predicted_path`` (``nav_msgs/Path``
in ``odom``, not on a tick without a prediction) and a ``/diagnostics`` status.

Free-running (default): a timer on the node clock ticks every ``mpc.sample_time``; the solve
runs on a worker thread, and a one-shot timer ``deadline`` s of node time after the tick is the
deadline: if the solve has not returned, the mu published is :meth:`AnytimeMpc.cut`'s (the best
feasible iterate so far, else 0) and the solve stops at its next iteration. Lockstep
(``lockstep.enabled``): a tick on each odometry stamped at a multiple of ``mpc.sample_time``
(or at a leg switch) once ``guidance/state`` of the same stamp is there, solved to the end, so a
run is deterministic and equals its headless twin. Every mu passes ``check_mu`` at the tick's
state before it leaves. ``test.solve_delay_s`` (test only) sleeps before every SQP iteration.
"""

from __future__ import annotations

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
from ..core.mpc import MpcResult
from ..core.planner import AnytimeMpc, PlanRequest
from ..core.plausibility import OdometryGate
from ..core.tick_policy import (FreeTick, TickDecision, TickPolicy, predicted_path_points,
                                tick_level, tick_record)
from ..errors import InputError
from .common import (ERROR, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK, PUB_QOS, WARN,
                     DiagnosticsWatch, Outputs, Readiness, Seconds, Trust, diagnostic_array,
                     now_seconds, odometry_state, path_msg, run_node, stamp_seconds,
                     stamped_record)
from .params import NodeParameters
from .planner_config import (GROUPS, PlannerConfig, build_config, build_mpc, build_planner,
                             odom_check)
from .worker import OneShot, Worker

NODE_NAME = 'mpc_planner'
LEVELS = {'ok': OK, 'warn': WARN, 'error': ERROR}
#: the policy's counters, read as the node's (diagnostics and tests)
COUNTERS = ('ticks', 'fallbacks', 'deadline_misses', 'busy_ticks', 'odom_dropped',
            'refused_steps', 'switch_ticks', 'state_dropped', 'last_status')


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
        self._params = NodeParameters(self, GROUPS, build_config,
                                      cli_args=kwargs.get('cli_args'))
        cfg: PlannerConfig = self._params.config
        self._cfg, self._generation = cfg, 0
        self._anytime = build_mpc(cfg)
        self._check = odom_check(cfg)
        self.gate = OdometryGate(cfg.plausibility)
        self._lockstep = cfg.lockstep.enabled
        self.policy = TickPolicy(build_planner(cfg), cfg.path_ned, cfg.guidance,
                                 cfg.mpc.sample_time, cfg.mpc.horizon, self._lockstep,
                                 cfg.settings.tick_on_first_state, self.gate,
                                 before_tick=self._maybe_reconfigure)
        self._lock = threading.Lock()
        self._job: _Job | None = None
        self.out = Outputs(self, LOCKSTEP_PUB_QOS if self._lockstep else PUB_QOS)
        for topic, typ in ((c.MU, Float64), (c.MU_STAMPED, Float64MultiArray),
                           (c.TICK, Float64MultiArray), (c.PREDICTED_DELTA, Float64MultiArray),
                           (c.MU_BOUNDS, Float64MultiArray), (c.DIAGNOSTICS, DiagnosticArray),
                           (c.PREDICTED_PATH, NavPath)):
            self.out.add(topic, typ)
        qos = LOCKSTEP_QOS if self._lockstep else LATEST_QOS
        self.trust = Trust(self)
        self.trust.clock(cfg.trusted.plant, self._lockstep)  # (first: Trust.clock)
        subs = [self.trust.subscribe(Odometry, c.ODOM, self._on_odom, qos, cfg.trusted.plant),
                self.trust.subscribe(Float64MultiArray, c.GUIDANCE_STATE, self._on_state, qos,
                                     cfg.trusted.autopilot)]
        self.ready = Readiness(self, subs, [self.out.publisher(c.MU_STAMPED if self._lockstep
                                                               else c.MU)], self.trust)
        self._worker: Worker[_Job] = Worker('mpc_solver', self._solve_job)
        self._timer = None if self._lockstep else self.create_timer(cfg.mpc.sample_time,
                                                                    self._tick)
        self._deadline = OneShot(self)
        #: a status also without ticks (no inputs, a lockstep wait, the clock held at 0)
        self.diag_watch = DiagnosticsWatch(self, cfg.mpc.sample_time, self._idle_diagnostics)
        self.get_logger().info(
            f'MPC: T_s = {cfg.mpc.sample_time} s, H_p = {cfg.mpc.horizon}, backend '
            f'{cfg.settings.mpc_backend}, '
            + ('lockstep (solved to the end at every sample)' if self._lockstep else
               f'deadline {cfg.settings.deadline} s')
            + (f', TEST solve delay {cfg.test.solve_delay_s} s per iteration'
               if cfg.test.solve_delay_s else ''))

    def __getattr__(self, name: str) -> Any:
        """The policy's :data:`COUNTERS` read as the node's."""
        if name in COUNTERS and 'policy' in self.__dict__:
            return getattr(self.policy, name)
        raise AttributeError(name)

    def _maybe_reconfigure(self) -> None:
        """A live parameter change: new planner and checks now; a new solver (built here,
        between ticks) when an MPC setting changed."""
        if self._params.generation == self._generation:
            return
        self._generation = self._params.generation
        old, cfg = self._cfg, self._params.config
        self._cfg = cfg
        ticks = self.policy.ticks
        self.policy.planner = build_planner(cfg)
        self.policy.planner.ticks = ticks
        self._check = odom_check(cfg)
        self.gate.params = cfg.plausibility
        if old.solver_key() != cfg.solver_key():
            self._anytime = build_mpc(cfg)

    # --- inputs ------------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            odom = odometry_state(msg, now_seconds(self), self._check, self.gate)
        except InputError as err:
            self.get_logger().warning(f'dropped odometry: {err}', throttle_duration_sec=2.0)
            self._act(self.policy.on_odom_dropped(stamp_seconds(msg.header.stamp), str(err)))
            return
        self._act(self.policy.on_odom(odom))

    def _on_state(self, msg: Float64MultiArray) -> None:
        self._act(self.policy.on_state(msg.data))

    def _act(self, what: FreeTick | TickDecision | None) -> None:
        if isinstance(what, FreeTick):
            self._tick(switch=what.switch)
        elif isinstance(what, TickDecision):  # lockstep: answered here, solved to the end
            if what.log:
                self.get_logger().error(what.log)
            if what.result is not None:
                self._publish(what.request, what.result, what.stamp, time.monotonic(),
                              what.delta, what.count)
                return
            assert what.request is not None
            self._publish_bounds(what.request)
            res = self._anytime.solve(what.request)
            assert res is not None
            self._publish(what.request, res, what.stamp, time.monotonic(), what.delta)

    # --- the free-running tick ---------------------------------------------------------------
    def _tick(self, switch: bool = False) -> None:
        t_wall = time.monotonic()
        now = now_seconds(self)
        self._maybe_reconfigure()
        job = self._job
        d = self.policy.free_tick(now, switch, lambda: job.req if job is not None
                                  and not job.done.is_set() else None)
        if d.clock_jumped:
            self.get_logger().warning('the clock jumped back: forgetting odometry and Delta')
        if d.request is not None:
            self._publish_bounds(d.request)
        if d.result is not None:
            self.get_logger().warning(d.log, throttle_duration_sec=5.0)
            self._publish(d.request, d.result, now, t_wall, d.delta, d.count)
            return
        assert d.request is not None
        job = self._job = _Job(d.request, self._anytime, t_wall, self._cfg.test.solve_delay_s)
        # from here the deadline owns the tick if it comes first, even if the worker thread has
        # not started the solve yet (a loaded machine)
        job.anytime.begin(job.req)
        self._deadline.start(self._cfg.settings.deadline, lambda: self._on_deadline(job))
        self._worker.submit(job)

    def _on_deadline(self, job: _Job) -> None:
        res = job.anytime.cut(job.req, time.monotonic() - job.t_wall)
        self.policy.on_deadline(res)
        if res is not None:  # the solve had not returned: publish its incumbent (or 0)
            self._publish(job.req, res, job.req.stamp, job.t_wall, job.req.state.delta)

    def _solve_job(self, job: _Job) -> bool:
        def hook(_k: int) -> None:
            if job.delay_s > 0.0:
                time.sleep(job.delay_s)
        res = job.anytime.solve(job.req, iteration_hook=hook)
        job.done.set()
        self.policy.on_solved(res)
        if res is not None:
            try:
                self._publish(job.req, res, job.req.stamp, job.t_wall, job.req.state.delta)
            except Exception:  # noqa: BLE001 - Ctrl-C mid-solve: the context is gone
                if self.context.ok():
                    raise
                return False
        return True

    # --- output ------------------------------------------------------------------------------
    def _publish_bounds(self, req: PlanRequest) -> None:
        b, a = req.bounds, self._cfg.stability_set.params.alpha
        self.out.publish(c.MU_BOUNDS, Float64MultiArray(
            data=[float(b.low), float(b.high), a * b.lambda1, a * b.lambda2]))

    def _publish(self, req: PlanRequest | None, res: MpcResult, t_node: float, t_wall: float,
                 delta: float, count: bool = True) -> None:
        mu, pol, cfg = float(res.mu), self.policy, self._cfg
        with self._lock:
            self.out.publish(c.MU, Float64(data=mu))
            low, high = (req.bounds.low, req.bounds.high) if req is not None else (0.0, 0.0)
            self.out.publish(c.MU_STAMPED, stamped_record(
                c.MU_STAMPED, (t_node, mu, low, high, float(pol.leg_of(req)))))
            self.out.publish(c.TICK, stamped_record(c.TICK, tick_record(t_node, res, low, high)))
            pred = np.asarray(res.predicted_delta, dtype=float)
            if not np.all(np.isfinite(pred)):
                pred = np.full(cfg.mpc.horizon + 1, delta)
            self.out.publish(c.PREDICTED_DELTA, Float64MultiArray(data=[float(x) for x in pred]))
            geom = pol.take_geometry(req)
            pts = predicted_path_points(res, geom, cfg.guidance, cfg.mpc.sample_time) \
                if geom is not None else None
            if pts is not None:
                self.out.publish(c.PREDICTED_PATH, path_msg(pts, t_node, cfg.settings.frame_id))
            delays = ((time.monotonic() - t_wall) * 1e3, (now_seconds(self) - t_node) * 1e3)
            tick = pol.published(req, res, count)
            foreign = self.trust.problems()
            level = tick_level(res, bool(foreign))
            if res.rejected or res.error:
                self.get_logger().error(res.message)
            values = pol.tick_values(tick, req, res, delays, cfg.settings.deadline,
                                     self._anytime.rejected, self._anytime.solver_errors,
                                     Seconds(t_node))
            values += self.trust.values() + self.out.counters()
            self.out.publish(c.DIAGNOSTICS, diagnostic_array(
                self, t_node, LEVELS[level], '; '.join(foreign + [res.message]), values))
            self.diag_watch.sent()

    def _idle_diagnostics(self) -> None:
        """The steady fallback: no tick for 1.25 periods of wall time - say what is missing.
        Not a tick's status: no ``status``, ``tick_time`` or ``message`` keys (readers of the
        planner's ticks go by them), ``idle`` says why instead."""
        text = self.policy.idle_text()
        foreign = self.trust.problems()
        with self._lock:
            pol = self.policy
            values: list[tuple[str, object]] = [
                ('idle', text), ('ticks', pol.ticks), ('fallbacks', pol.fallbacks),
                ('deadline_misses', pol.deadline_misses), ('odom_dropped', pol.odom_dropped),
                ('odom_implausible', self.gate.dropped)]
            values += self.trust.values() + self.out.counters()
            self.out.publish(c.DIAGNOSTICS, diagnostic_array(
                self, now_seconds(self), ERROR if foreign else WARN,
                '; '.join(foreign + [text]), values))
            self.diag_watch.sent()

    def destroy_node(self) -> None:
        """Stop the worker thread (bounded join), then destroy the node."""
        job = self._job
        if job is not None:
            job.anytime.cut(job.req, 0.0)  # a solve under way stops at its next iteration
        self._worker.stop(2.0 + 2.0 * self._cfg.test.solve_delay_s)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(MpcPlanner, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

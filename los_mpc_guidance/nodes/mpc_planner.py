"""``mpc_planner``: the anytime MPC of mu = Delta_dot (paper eqs. 18-23), a thin node.

The decisions are the core's :class:`~los_mpc_guidance.core.tick_policy.TickPolicy` (which
input or timer tick is answered, and how), the request the core's ``Planner``'s, the solve the
core's ``AnytimeMpc``'s (the MPC on its ``mpc_backend``, ``buffered`` by default). Per tick it
publishes ``guidance/mu_bounds`` (when the tick starts), then ``guidance/mu``,
``guidance/mu_stamped``, ``guidance/tick``, ``guidance/predicted_delta``,
``guidance/predicted_path`` (not without a prediction) and ``/diagnostics`` (docs/topics.md).
Free-running: a timer every ``mpc.sample_time`` of the node clock; the solve on a worker
thread, a one-shot timer ``deadline`` s later publishes :meth:`AnytimeMpc.cut`'s mu if the solve
has not returned. Lockstep: each answered step is solved to the end (the plant waits), so a run
equals its headless twin. ``test.solve_delay_s`` (test only) slows every SQP iteration.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as NavPath
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core.mpc import MpcResult
from ..core.planner import PlanRequest
from ..core.plausibility import OdometryGate
from ..core.tick_policy import (FreeTick, SolveJob, TickDecision, TickPolicy,
                                predicted_delta, predicted_path_points, tick_level,
                                tick_record)
from ..errors import InputError
from .common import (ERROR, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK, PUB_QOS, WARN,
                     DiagnosticsWatch, Outputs, Readiness, Seconds, Trust, diagnostic_array,
                     now_seconds, odometry_state, path_msg, run_node, stamp_seconds,
                     stamped_record)
from .params import NodeParameters
from .planner_config import (GROUPS, PlannerConfig, build_config, build_mpc, build_planner,
                             describe, odom_check)
from .worker import OneShot, Worker

NODE_NAME = 'mpc_planner'
LEVELS = {'ok': OK, 'warn': WARN, 'error': ERROR}
#: what the planner publishes (docs/topics.md)
OUTPUTS = ((c.MU, Float64), (c.MU_STAMPED, Float64MultiArray), (c.TICK, Float64MultiArray),
           (c.PREDICTED_DELTA, Float64MultiArray), (c.MU_BOUNDS, Float64MultiArray),
           (c.DIAGNOSTICS, DiagnosticArray), (c.PREDICTED_PATH, NavPath))
#: the policy's counters, read as the node's (diagnostics and tests)
COUNTERS = ('ticks', 'fallbacks', 'deadline_misses', 'busy_ticks', 'odom_dropped',
            'refused_steps', 'switch_ticks', 'state_dropped', 'last_status')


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
        self._job: SolveJob | None = None
        self.out = Outputs(self, LOCKSTEP_PUB_QOS if self._lockstep else PUB_QOS)
        for topic, typ in OUTPUTS:
            self.out.add(topic, typ)
        qos = LOCKSTEP_QOS if self._lockstep else LATEST_QOS
        self.trust = Trust(self)
        self.trust.clock(cfg.trusted.plant, self._lockstep)  # (first: Trust.clock)
        subs = [self.trust.subscribe(Odometry, c.ODOM, self._on_odom, qos, cfg.trusted.plant),
                self.trust.subscribe(Float64MultiArray, c.GUIDANCE_STATE, self._on_state, qos,
                                     cfg.trusted.autopilot)]
        self.ready = Readiness(self, subs, [self.out.publisher(c.MU_STAMPED if self._lockstep
                                                               else c.MU)], self.trust)
        self._worker: Worker[SolveJob] = Worker('mpc_solver', self._solve_job)
        self._timer = None if self._lockstep else self.create_timer(cfg.mpc.sample_time,
                                                                    self._tick)
        self._deadline = OneShot(self)
        #: a status also without ticks (no inputs, a lockstep wait, the clock held at 0)
        self.diag_watch = DiagnosticsWatch(self, cfg.mpc.sample_time, self._idle_diagnostics)
        self.get_logger().info(describe(cfg))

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
        self.policy.replan(build_planner(cfg))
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
        job = self._job = SolveJob(d.request, self._anytime, t_wall, self._cfg.test.solve_delay_s)
        # from here the deadline owns the tick if it comes first, even if the worker thread has
        # not started the solve yet (a loaded machine)
        job.anytime.begin(job.req)
        self._deadline.start(self._cfg.settings.deadline, lambda: self._on_deadline(job))
        self._worker.submit(job)

    def _on_deadline(self, job: SolveJob) -> None:
        res = job.anytime.cut(job.req, time.monotonic() - job.t_wall)
        self.policy.on_deadline(res)
        if res is not None:  # the solve had not returned: publish its incumbent (or 0)
            self._publish(job.req, res, job.req.stamp, job.t_wall, job.req.state.delta)

    def _solve_job(self, job: SolveJob) -> bool:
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
            self.out.publish(c.PREDICTED_DELTA, Float64MultiArray(
                data=predicted_delta(res, cfg.mpc.horizon, delta)))
            pts = predicted_path_points(res, pol.take_geometry(req), cfg.guidance,
                                        cfg.mpc.sample_time)
            if pts is not None:
                self.out.publish(c.PREDICTED_PATH, path_msg(pts, t_node, cfg.settings.frame_id))
            delays = ((time.monotonic() - t_wall) * 1e3, (now_seconds(self) - t_node) * 1e3)
            tick = pol.published(req, res, count)
            foreign = self.trust.problems()
            if res.rejected or res.error:
                self.get_logger().error(res.message)
            values = pol.tick_values(tick, req, res, delays, cfg.settings.deadline,
                                     self._anytime.rejected, self._anytime.solver_errors,
                                     Seconds(t_node))
            values += self.trust.values() + self.out.counters()
            self.out.publish(c.DIAGNOSTICS, diagnostic_array(
                self, t_node, LEVELS[tick_level(res, bool(foreign))],
                '; '.join(foreign + [res.message]), values))
            self.diag_watch.sent()

    def _idle_diagnostics(self) -> None:
        """No tick for 1.25 periods of wall time: say what is missing (no ``status``,
        ``tick_time`` or ``message`` keys: readers of the planner's ticks go by them)."""
        text, values = self.policy.idle_values()
        foreign = self.trust.problems()
        with self._lock:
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

"""``autopilot``: integrates Delta and applies the LOS autopilot (4)-(6) at the control rate.

Every ``1 / control_rate`` s of the node clock (honours ``use_sim_time``) it takes the newest
good odometry (converted to NED/FRD in core/frames.py), the planner's mu (``guidance/mu``),
integrates ``Delta_dot = mu`` with the core's :class:`DeltaIntegrator` (per-step clamp to the
admissible interval of Theorem 1 by default; ``clamp_per_step: false`` is the paper-faithful
mode), evaluates (4)-(5) with the core's :class:`Autopilot` and publishes ``cmd/surge`` (T_u, N)
and ``cmd/rudder`` (T_r, N m, positive turns the bow to starboard), ``guidance/delta`` (the
Delta after this step, m) and ``guidance/cross_track_error`` (the paper's y, m, positive to
starboard of the path direction).

Faults: a mu older than ``mu_timeout`` is replaced by mu = 0 (Delta held: still stable by
Theorem 1), with a throttled warning and the ``mu_timeouts`` counter. Odometry that is not
finite, has a zero/non-unit quaternion, a stamp more than ``odom_max_age`` old or
``odom_max_future`` ahead, or unexpected frame ids is dropped (``odom_dropped``); when the last
good odometry is older than ``odom_timeout`` the autopilot publishes zero commands and holds
Delta (``odom_timeouts``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64

from ..core.frames import EnuPath, NedState
from ..core.guidance import Autopilot, GuidanceParams, StraightPath
from ..core.model import VesselModel, VesselParams
from ..core.stability import DeltaIntegrator, StabilityParams, StabilitySet
from ..errors import InputError, ParameterError
from .common import (LATEST_QOS, OK, PUB_QOS, RELIABLE_QOS, WARN, OdomCheck, diagnostic_array,
                     now_seconds, odometry_state, run_node)
from .params import (GUIDANCE, PATH, STABILITY, VESSEL, Group, Meta, NodeParameters,
                     check_theorem1, finite_positive)

NODE_NAME = 'autopilot'


@dataclass(frozen=True)
class AutopilotSettings:
    """The autopilot node's own settings (Hz, m, s)."""

    control_rate: float = 50.0
    delta0: float = 6.0
    clamp_per_step: bool = True
    mu_timeout: float = 2.5
    odom_timeout: float = 0.5
    odom_max_age: float = 1.0
    odom_max_future: float = 0.5
    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    diagnostics_period: float = 1.0
    trigger: str = 'timer'

    def __post_init__(self) -> None:
        for name in ('control_rate', 'delta0', 'mu_timeout', 'odom_timeout', 'odom_max_age',
                     'odom_max_future', 'diagnostics_period'):
            finite_positive(name, getattr(self, name))
        if not self.frame_id:
            raise ParameterError('frame_id must not be empty')
        if self.trigger not in ('timer', 'odom'):
            raise ParameterError(f"trigger = {self.trigger!r} must be 'timer' or 'odom'")


_M = Meta
AUTOPILOT = Group('', AutopilotSettings, {
    'control_rate': _M('control rate (timer on the node clock), Hz', 0.1, 1000.0, read_only=True),
    'delta0': _M('initial lookahead Delta(0), m (must lie in [stability.delta1, '
                 'stability.delta2])', 0.0, 1000.0, read_only=True),
    'clamp_per_step': _M('clamp mu to the admissible interval at every control step (false: '
                         'paper-faithful, mu held over the sample)'),
    'mu_timeout': _M('a mu older than this is replaced by mu = 0 (Delta held), s', 0.0, 3600.0),
    'odom_timeout': _M('with no good odometry for this long: zero commands, Delta held, s',
                       0.0, 3600.0),
    'odom_max_age': _M('odometry stamped more than this before the node clock is dropped, s',
                       0.0, 3600.0),
    'odom_max_future': _M('odometry stamped more than this after the node clock is dropped, s',
                          0.0, 3600.0),
    'frame_id': _M('expected odometry header.frame_id', read_only=True),
    'child_frame_id': _M("expected odometry child_frame_id ('' accepts any)", read_only=True),
    'diagnostics_period': _M('period of the /diagnostics status, s (node clock)', 0.01, 3600.0,
                             read_only=True),
    'trigger': _M("'timer': compute at control_rate on the node clock; 'odom': compute on each "
                  'good odometry message, stepping Delta by the stamps (lowest latency; the '
                  'timer then only watches for stale odometry)', read_only=True),
})


@dataclass(frozen=True)
class AutopilotConfig:
    vessel: VesselParams
    guidance: GuidanceParams
    stability: StabilityParams
    path: EnuPath
    settings: AutopilotSettings
    stability_set: StabilitySet

    @property
    def path_ned(self) -> StraightPath:
        return self.path.to_ned()


def _build(get: Any) -> AutopilotConfig:
    vessel, guidance, stability = get(VESSEL), get(GUIDANCE), get(STABILITY)
    settings = get(AUTOPILOT)
    sset = check_theorem1(vessel, guidance, stability)
    return AutopilotConfig(vessel, guidance, stability, get(PATH), settings, sset)


class AutopilotNode(Node):
    """LOS guidance + feedback-linearising autopilot, paper eqs. (4)-(6), Delta from mu."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, [VESSEL, GUIDANCE, STABILITY, PATH, AUTOPILOT],
                                      _build, live_check=self._live_check)
        cfg = self._params.config
        st = cfg.stability
        if not cfg.stability_set.delta_in_bounds(cfg.settings.delta0, 0.0):  # start-up only
            raise ParameterError(
                f'delta0 = {cfg.settings.delta0} must lie in [stability.delta1, '
                f'stability.delta2] = [{st.delta1}, {st.delta2}] (11)')
        self._apply(cfg)
        self._generation = 0
        self._integ = DeltaIntegrator(cfg.stability_set, cfg.settings.delta0,
                                      clamp=cfg.settings.clamp_per_step)
        self._odom: tuple[NedState, float] | None = None
        self._mu: tuple[float, float] | None = None  # (mu, receipt time on the node clock)
        self._t_start: float | None = None
        self._last_tick: float | None = None
        self._mu_stale = False
        self._odom_stale = True
        self.mu_applied = 0.0
        self.mu_cmd = 0.0
        self.clamped_steps = 0
        self.mu_timeouts = 0
        self.mu_dropped = 0
        self.odom_dropped = 0
        self.odom_timeouts = 0
        self.ticks = 0
        self._last_drop_reason = ''
        self._last_diag = -math.inf

        self._pub_surge = self.create_publisher(Float64, 'cmd/surge', PUB_QOS)
        self._pub_rudder = self.create_publisher(Float64, 'cmd/rudder', PUB_QOS)
        self._pub_delta = self.create_publisher(Float64, 'guidance/delta', PUB_QOS)
        self._pub_y = self.create_publisher(Float64, 'guidance/cross_track_error', PUB_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUB_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, LATEST_QOS)
        self.create_subscription(Float64, 'guidance/mu', self._on_mu, RELIABLE_QOS)
        self._period = 1.0 / cfg.settings.control_rate
        self._timer = self.create_timer(self._period, self._on_timer)

    # --- parameters ------------------------------------------------------------------------
    def _apply(self, cfg: AutopilotConfig) -> None:
        self._cfg = cfg
        self._path = cfg.path_ned
        self._autopilot = Autopilot(VesselModel(cfg.vessel), cfg.guidance)
        s = cfg.settings
        self._check = OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future)

    def _live_check(self, cfg: AutopilotConfig) -> None:
        delta = self._integ.delta
        if not cfg.stability_set.delta_in_bounds(delta, 0.0):
            raise ParameterError(
                f'the current Delta = {delta:.4f} m would lie outside the new [stability.delta1, '
                f'stability.delta2] = [{cfg.stability.delta1}, {cfg.stability.delta2}] (11)')

    def _maybe_reconfigure(self) -> None:
        if self._params.generation == self._generation:
            return
        self._generation = self._params.generation
        cfg = self._params.config
        self._apply(cfg)
        old = self._integ
        self._integ = DeltaIntegrator(cfg.stability_set, old.delta,
                                      clamp=cfg.settings.clamp_per_step)
        self._integ.steps, self._integ.violations = old.steps, old.violations

    # --- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            self._odom = odometry_state(msg, now_seconds(self), self._check)
        except InputError as err:
            self.odom_dropped += 1
            self._last_drop_reason = str(err)
            self.get_logger().warning(f'dropped odometry: {err}', throttle_duration_sec=2.0)
            return
        if self._cfg.settings.trigger == 'odom':
            self._step(self._odom[1])  # the measurement's own stamp is the control instant

    def _on_timer(self) -> None:
        if self._cfg.settings.trigger == 'odom':
            odom = self._odom
            if odom is not None and now_seconds(self) - odom[1] <= self._cfg.settings.odom_timeout:
                return  # odometry drives the control; the timer only watches for it going stale
        self._step(now_seconds(self))

    def _on_mu(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.mu_dropped += 1
            self.get_logger().warning(f'dropped a non-finite mu ({msg.data})',
                                      throttle_duration_sec=2.0)
            return
        self._mu = (float(msg.data), now_seconds(self))

    # --- control ---------------------------------------------------------------------------
    @property
    def delta(self) -> float:
        return self._integ.delta

    @property
    def violations_at_steps(self) -> int:
        return self._integ.violations

    def _step(self, now: float) -> None:
        """One control step at node time ``now``: Delta integration, (4)-(6), commands."""
        if self._last_tick is None:
            self._last_tick = self._t_start = now
            dt = self._period
        else:
            dt = now - self._last_tick
            if dt <= 0.0:  # the clock did not advance (or jumped back): nothing to integrate
                if dt < 0.0:  # a new time base (e.g. the /clock source restarted): inputs
                    # received "in the future" of it are forgotten, Delta is kept
                    self.get_logger().warning(
                        f'the clock jumped back by {-dt:.3f} s: forgetting odometry and mu')
                    self._last_tick = self._t_start = now
                    self._odom = None
                    self._mu = None
                return
            self._last_tick = now
            dt = min(dt, 5.0 * self._period)
        self._maybe_reconfigure()
        self.ticks += 1
        s = self._cfg.settings
        odom = self._odom
        if odom is None or now - odom[1] > s.odom_timeout:
            if not self._odom_stale:
                self.odom_timeouts += 1
            self._odom_stale = True
            if self.ticks > 1:
                self.get_logger().warning(
                    f'no good odometry for more than odom_timeout = {s.odom_timeout} s: zero '
                    'commands, Delta held', throttle_duration_sec=2.0)
            self._publish(0.0, 0.0, math.nan)
            self._maybe_diagnostics(now)
            return
        self._odom_stale = False
        state = odom[0]
        mu_cmd = self._current_mu(now, s.mu_timeout)
        along, y = self._path.errors(state.x, state.y)
        del along
        psi_rel = self._path.relative_heading(state.psi)
        delta = self._integ.delta
        mu = self._integ.step(mu_cmd, y, dt)
        if abs(mu - mu_cmd) > 1e-12:
            self.clamped_steps += 1
        self.mu_cmd, self.mu_applied = mu_cmd, mu
        out = self._autopilot.compute(y, psi_rel, state.u, state.v, state.r, delta, mu,
                                      self._path.course)
        if not (math.isfinite(out.thrust_u) and math.isfinite(out.thrust_r)):
            self.get_logger().error('the control law gave a non-finite command: publishing 0',
                                    throttle_duration_sec=2.0)
            self._publish(0.0, 0.0, y)
        else:
            self._publish(out.thrust_u, out.thrust_r, y)
        self._maybe_diagnostics(now)

    def _current_mu(self, now: float, timeout: float) -> float:
        ref = self._mu[1] if self._mu is not None else self._t_start
        assert ref is not None
        if now - ref > timeout:
            if not self._mu_stale:
                self.mu_timeouts += 1
                self.get_logger().warning(
                    f'no mu for more than mu_timeout = {timeout} s: using mu = 0 (Delta held, '
                    'stable by Theorem 1)')
            else:
                self.get_logger().warning('still no fresh mu: mu = 0', throttle_duration_sec=5.0)
            self._mu_stale = True
            return 0.0
        if self._mu_stale and self._mu is not None:
            self.get_logger().info('mu is arriving again')
        self._mu_stale = False
        return self._mu[0] if self._mu is not None else 0.0

    def _publish(self, t_u: float, t_r: float, y: float) -> None:
        self._pub_surge.publish(Float64(data=t_u))
        self._pub_rudder.publish(Float64(data=t_r))
        self._pub_delta.publish(Float64(data=self._integ.delta))
        if math.isfinite(y):
            self._pub_y.publish(Float64(data=y))

    def _maybe_diagnostics(self, now: float) -> None:
        if now - self._last_diag < self._cfg.settings.diagnostics_period:
            return
        self._last_diag = now
        problems = []
        if self._odom_stale:
            problems.append('no good odometry: zero commands')
        if self._mu_stale:
            problems.append('mu timed out: mu = 0')
        level = WARN if problems else OK
        message = '; '.join(problems) or 'running'
        self._diag_pub.publish(diagnostic_array(self, now, level, message, [
            ('delta', self._integ.delta), ('mu_applied', self.mu_applied),
            ('mu_commanded', self.mu_cmd), ('clamped_steps', self.clamped_steps),
            ('violations_at_steps', self._integ.violations), ('steps', self._integ.steps),
            ('mu_timeouts', self.mu_timeouts), ('mu_dropped', self.mu_dropped),
            ('odom_dropped', self.odom_dropped), ('odom_timeouts', self.odom_timeouts),
            ('last_odom_drop', self._last_drop_reason or '-'), ('ticks', self.ticks),
        ]))


def main(args: list[str] | None = None) -> int:
    return run_node(AutopilotNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

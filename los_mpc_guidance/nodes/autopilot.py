"""``autopilot``: LOS guidance (6) + the feedback-linearising autopilot (4)-(5), a thin node.

All per-step logic is the core's :class:`~los_mpc_guidance.core.controller.GuidanceController`
(Delta integration with the per-step clamp of Theorem 1, input freshness, clock jumps); this
node declares its parameters, converts messages (core/frames.py), calls it and publishes:

- ``cmd/surge`` (T_u, N), ``cmd/rudder`` (T_r, N m, positive turns the bow to starboard),
  ``guidance/delta`` (Delta after this step's mu is applied, m), ``guidance/cross_track_error``
  (the paper's y, m, positive to starboard of the path direction), as ``Float64``;
- the stamped records ``guidance/state`` and ``cmd/stamped`` (``contract.py``).

Triggers: ``timer`` (default, free-running: a step at ``control_rate`` on the node clock),
``odom`` (a step on each good odometry message, at its stamp) and lockstep
(``lockstep.enabled``: like ``odom``, and at each multiple of ``lockstep.mu_period`` the step
waits for that tick's ``guidance/mu_stamped`` before commanding; a newer odometry ends the wait).

Faults (the controller's): mu older than ``mu_timeout`` -> mu = 0 (Delta held, still stable);
odometry that is not finite, has a bad quaternion, a stamp outside [now - ``odom_max_age``,
now + ``odom_max_future``], unexpected frames, or a position, speed or jump the vessel cannot
have (``plausibility.*``, core/plausibility.py) is dropped and counted; no good odometry for
``odom_timeout`` -> zero commands, Delta held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core.controller import ControllerSettings, ControlOutput, GuidanceController
from ..core.frames import EnuPath
from ..core.guidance import GuidanceParams, StraightPath
from ..core.model import VesselModel, VesselParams
from ..core.plausibility import PlausibilityParams
from ..core.stability import StabilityParams, StabilitySet
from ..errors import InputError, ParameterError
from .common import (ERROR, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK, PUB_QOS,
                     RELIABLE_QOS, WARN, DiagnosticsWatch,
                     OdomCheck, Outputs, Readiness, Trust, diagnostic_array, now_seconds,
                     odometry_state, run_node, stamped_record)
from .params import (GUIDANCE, LOCKSTEP, PATH, PLAUSIBILITY, STABILITY, TRUSTED, VESSEL, Group,
                     LockstepParams, Meta, NodeParameters, TrustedParams, check_plausibility,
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
                         'paper-faithful, mu held over the sample); read-only: a run is in one '
                         'mode from start to end', read_only=True),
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
    lockstep: LockstepParams
    plausibility: PlausibilityParams
    stability_set: StabilitySet
    trusted: TrustedParams = TrustedParams()

    @property
    def path_ned(self) -> StraightPath:
        return self.path.to_ned()

    def controller_settings(self) -> ControllerSettings:
        s, ls = self.settings, self.lockstep
        return ControllerSettings(period=1.0 / s.control_rate, clamp_per_step=s.clamp_per_step,
                                  mu_timeout=s.mu_timeout, odom_timeout=s.odom_timeout,
                                  mu_period=ls.mu_period if ls.enabled else None)


def _build(get: Any) -> AutopilotConfig:
    vessel, guidance, stability = get(VESSEL), get(GUIDANCE), get(STABILITY)
    settings = get(AUTOPILOT)
    sset = check_theorem1(vessel, guidance, stability)
    plausibility = get(PLAUSIBILITY)
    check_plausibility(vessel, plausibility)
    return AutopilotConfig(vessel, guidance, stability, get(PATH), settings, get(LOCKSTEP),
                           plausibility, sset, get(TRUSTED))


class AutopilotNode(Node):
    """LOS guidance + feedback-linearising autopilot, paper eqs. (4)-(6), Delta from mu."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, [VESSEL, GUIDANCE, STABILITY, PATH, AUTOPILOT,
                                             LOCKSTEP, PLAUSIBILITY, TRUSTED], _build,
                                      live_check=self._live_check)
        cfg = self._cfg = self._params.config
        st = cfg.stability
        if not cfg.stability_set.delta_in_bounds(cfg.settings.delta0, 0.0):  # start-up only
            raise ParameterError(
                f'delta0 = {cfg.settings.delta0} must lie in [stability.delta1, '
                f'stability.delta2] = [{st.delta1}, {st.delta2}] (11)')
        self._generation = 0
        self._ctl = GuidanceController(VesselModel(cfg.vessel), cfg.guidance, cfg.stability_set,
                                       cfg.path_ned, cfg.settings.delta0,
                                       cfg.controller_settings(), cfg.plausibility)
        self._check = self._odom_check(cfg)
        self._lockstep = cfg.lockstep.enabled
        self._trigger = 'odom' if self._lockstep else cfg.settings.trigger
        self._pending: float | None = None  # lockstep: the stamp whose mu is awaited
        self.odom_dropped = 0
        self._last_drop_reason = ''
        self._last_diag = -math.inf

        self.out = Outputs(self, LOCKSTEP_PUB_QOS if self._lockstep else PUB_QOS)
        for topic, typ in ((c.CMD_SURGE, Float64), (c.CMD_RUDDER, Float64),
                           (c.CMD_STAMPED, Float64MultiArray), (c.DELTA, Float64),
                           (c.CROSS_TRACK, Float64), (c.GUIDANCE_STATE, Float64MultiArray),
                           (c.DIAGNOSTICS, DiagnosticArray)):
            self.out.add(topic, typ)
        tr = cfg.trusted
        self.trust = Trust(self)
        odom_sub = self.trust.subscribe(Odometry, c.ODOM, self._on_odom,
                                        LOCKSTEP_QOS if self._lockstep else LATEST_QOS, tr.plant)
        self.trust.watch(c.CLOCK, tr.plant)
        if self._lockstep:
            mu_sub = self.trust.subscribe(Float64MultiArray, c.MU_STAMPED,
                                          self._on_mu_stamped, LOCKSTEP_QOS, tr.planner)
            self.ready = Readiness(self, [odom_sub] + ([mu_sub] if cfg.lockstep.with_planner
                                                       else []),
                                   [self.out.publisher(c.CMD_STAMPED)]
                                   + ([self.out.publisher(c.GUIDANCE_STATE)]
                                      if cfg.lockstep.with_planner else []), self.trust)
        else:
            self.trust.subscribe(Float64, c.MU, self._on_mu, RELIABLE_QOS, tr.planner)
            self.ready = Readiness(self, [odom_sub], [self.out.publisher(c.CMD_SURGE)],
                                   self.trust)
        self._period = 1.0 / cfg.settings.control_rate
        self._timer = self.create_timer(self._period, self._on_timer)
        #: a status also without steps (no odometry, a lockstep wait, the clock held at 0)
        self.diag_watch = DiagnosticsWatch(self, cfg.settings.diagnostics_period,
                                           lambda: self._diagnostics(now_seconds(self)))

    @staticmethod
    def _odom_check(cfg: AutopilotConfig) -> OdomCheck:
        s = cfg.settings
        return OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future)

    # --- parameters ------------------------------------------------------------------------
    def _live_check(self, cfg: AutopilotConfig) -> None:
        delta = self._ctl.delta
        if not cfg.stability_set.delta_in_bounds(delta, 0.0):
            raise ParameterError(
                f'the current Delta = {delta:.4f} m would lie outside the new [stability.delta1, '
                f'stability.delta2] = [{cfg.stability.delta1}, {cfg.stability.delta2}] (11)')

    def _maybe_reconfigure(self) -> None:
        if self._params.generation == self._generation:
            return
        self._generation = self._params.generation
        cfg = self._cfg = self._params.config
        self._ctl.reconfigure(VesselModel(cfg.vessel), cfg.guidance, cfg.stability_set,
                              cfg.path_ned, cfg.controller_settings(), cfg.plausibility)
        self._check = self._odom_check(cfg)

    # --- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            state, stamp = odometry_state(msg, now_seconds(self), self._check)
            self._ctl.on_odometry(state, stamp)  # the plausibility gate (core/plausibility.py)
        except InputError as err:
            self.odom_dropped += 1
            self._last_drop_reason = str(err)
            self.get_logger().warning(f'dropped odometry: {err}', throttle_duration_sec=2.0)
            return
        if self._trigger == 'odom':
            if self._pending is not None and not c.same_stamp(self._pending, stamp):
                self._pending = None  # a newer odometry ends the wait for an older step's mu
            self._run(stamp)  # the measurement's own stamp is the control instant

    def _on_timer(self) -> None:
        if self._trigger == 'odom':
            odom = self._ctl.odometry
            if odom is not None and now_seconds(self) - odom[1] <= self._cfg.settings.odom_timeout:
                return  # odometry drives the control; the timer only watches for it going stale
            if self._lockstep and odom is not None:
                return  # lockstep: the plant holds time until this node answers
        self._run(now_seconds(self))

    def _on_mu(self, msg: Float64) -> None:
        try:
            self._ctl.on_mu(msg.data, now_seconds(self))
        except InputError as err:
            self.get_logger().warning(f'dropped mu: {err}', throttle_duration_sec=2.0)

    def _on_mu_stamped(self, msg: Float64MultiArray) -> None:
        if len(msg.data) < 2:
            self._ctl.status.mu_dropped += 1
            return
        stamp, mu = float(msg.data[0]), float(msg.data[1])
        try:
            self._ctl.on_mu(mu, stamp)
        except InputError as err:
            self.get_logger().warning(f'dropped mu: {err}', throttle_duration_sec=2.0)
            return
        if self._pending is not None and c.same_stamp(self._pending, stamp):
            self._pending = None
            self._command(stamp)

    # --- control ---------------------------------------------------------------------------
    @property
    def delta(self) -> float:
        return self._ctl.delta

    @property
    def violations_at_steps(self) -> int:
        return self._ctl.violations_at_steps

    @property
    def ticks(self) -> int:
        return self._ctl.status.ticks

    @property
    def odom_timeouts(self) -> int:
        return self._ctl.status.odom_timeouts

    def _run(self, now: float) -> None:
        """One control instant at ``now``: Delta to ``now``, the state record, the commands
        (or, in lockstep at a planner instant, the wait for its mu)."""
        self._maybe_reconfigure()
        snap = self._ctl.advance(now)
        self._log_events()
        if snap is None:
            return
        self.out.publish(c.GUIDANCE_STATE, stamped_record(
            c.GUIDANCE_STATE, (snap.stamp, snap.delta, snap.mu_prev, snap.cross_track)))
        if self._lockstep and self._cfg.lockstep.with_planner and self._ctl.mu_due(now):
            self._pending = now
            return
        self._command(now)

    def _command(self, now: float) -> None:
        out = self._ctl.control(now)
        self._log_events()
        self._publish(out)
        self._maybe_diagnostics(now)

    def _publish(self, out: ControlOutput) -> None:
        self.out.publish(c.CMD_SURGE, Float64(data=out.thrust_u))
        self.out.publish(c.CMD_RUDDER, Float64(data=out.thrust_r))
        self.out.publish(c.DELTA, Float64(data=out.delta + self._period * out.mu_applied))
        if math.isfinite(out.cross_track):
            self.out.publish(c.CROSS_TRACK, Float64(data=out.cross_track))
        # last: in lockstep the plant steps on as soon as it has this one
        self.out.publish(c.CMD_STAMPED, stamped_record(c.CMD_STAMPED, (
            out.stamp, out.thrust_u, out.thrust_r, out.mu_applied, out.delta)))

    def _log_events(self) -> None:
        log = self.get_logger()
        for text in self._ctl.status.take_events():
            if 'arriving again' in text or 'no longer bite' in text:
                log.info(text)
            else:
                log.warning(text, throttle_duration_sec=2.0)

    def _maybe_diagnostics(self, now: float) -> None:
        if 0.0 <= now - self._last_diag < self._cfg.settings.diagnostics_period:
            return  # (a clock jump back: a status at once)
        self._diagnostics(now)

    def _diagnostics(self, now: float) -> None:
        self._last_diag = now
        self.diag_watch.sent()
        st = self._ctl.status
        problems = []
        if st.odom_stale:
            problems.append('no good odometry: zero commands')
        if st.mu_stale:
            problems.append('mu timed out: mu = 0')
        foreign = self.trust.problems()
        level = ERROR if foreign else WARN if problems else OK
        message = '; '.join(foreign + problems) or 'running'
        values: list[tuple[str, object]] = [
            ('delta', self._ctl.delta), ('mu_applied', st.mu_applied),
            ('mu_commanded', st.mu_commanded), ('clamped_steps', st.clamped_steps),
            ('violations_at_steps', self._ctl.violations_at_steps), ('steps', self._ctl.steps),
            ('mu_timeouts', st.mu_timeouts), ('mu_dropped', st.mu_dropped),
            ('odom_dropped', self.odom_dropped), ('odom_implausible', st.odom_implausible),
            ('odom_timeouts', st.odom_timeouts), ('unusable_states', st.nonfinite_commands),
            ('thrust_saturated', st.thrust_saturated),
            ('clock_jumps', st.clock_jumps), ('delta_clamped', st.delta_clamped),
            ('last_odom_drop', self._last_drop_reason or '-'), ('ticks', st.ticks)]
        values += self.trust.values()
        values += self.out.counters()
        self.out.publish(c.DIAGNOSTICS, diagnostic_array(self, now, level, message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(AutopilotNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

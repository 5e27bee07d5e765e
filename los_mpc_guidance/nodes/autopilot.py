"""``autopilot``: LOS guidance (6) + the feedback-linearising autopilot (4)-(5), a thin node.

All per-step logic is the core's :class:`~los_mpc_guidance.core.controller.GuidanceController`
(Delta integration with the per-step clamp of Theorem 1, input freshness, clock jumps); this
node declares its parameters, converts messages (core/frames.py), calls it and publishes:

- ``cmd/surge`` (T_u, N), ``cmd/rudder`` (T_r, N m, positive turns the bow to starboard),
  ``guidance/delta`` (Delta after this step's mu is applied, m), ``guidance/cross_track_error``
  (the paper's y, m, positive to starboard of the path direction), as ``Float64``;
- the stamped records ``guidance/state`` (with the active leg, its line and the ILOS integral
  state: the planner solves for the leg this node follows) and ``cmd/stamped`` (``contract.py``);
- ``guidance/route_active`` (``nav_msgs/Path``, latched): the route followed (a single line as
  its first :data:`LINE_SHOWN_M` m), ``guidance/los_point`` (``geometry_msgs/PointStamped``):
  the LOS point Delta ahead of the vessel's projection on the active leg, at about
  ``viz_rate``;
- with ``output: setpoints`` (or ``both``) the LOS reference for another heading/speed
  controller: ``guidance/heading_setpoint`` (ENU yaw, rad), ``guidance/yaw_rate_setpoint``
  (rad/s, ENU/FLU) and ``guidance/speed_setpoint`` (u_d, m/s), as ``Float64``; ``setpoints``
  publishes no ``cmd/*`` (same controller, same Delta integration and per-step clamp).

Routes (core/route.py): ``route.waypoints`` (empty: the ``path.*`` line), or a ``nav_msgs/Path``
on ``guidance/route`` (reliable; from transient-local and volatile writers alike: two readers,
a transient-local writer's sample handled once; frame ``odom``) that replaces the route while
the node runs. A bad route parameter refuses start-up naming the rule; a bad ``Path`` is
rejected (counted in ``route_rejected``, its reason in ``/diagnostics``) and the route in force
goes on. At a leg switch (and at a new route) in lockstep the step waits for the planner's mu
of that instant, as at a planner instant, so a route run equals its headless twin.

Triggers: ``timer`` (default, free-running: a step at ``control_rate`` on the node clock),
``odom`` (a step on each good odometry message, at its stamp) and lockstep
(``lockstep.enabled``: like ``odom``, and at each multiple of ``lockstep.mu_period`` the step
waits for that tick's ``guidance/mu_stamped`` before commanding; a newer odometry ends the wait).

Faults (the controller's): mu older than ``mu_timeout`` -> mu = 0 (Delta held, still stable);
odometry that is not finite, has a bad quaternion, a stamp outside [now - ``odom_max_age``,
now + ``odom_max_future``] (the future bound free-running only: in lockstep the step's
odometry is paired by its stamp, ``OdomCheck.paired_by_stamp``), unexpected frames, or a
position, speed or jump the vessel cannot have (``plausibility.*``, core/plausibility.py) is
dropped and counted; no good odometry for ``odom_timeout`` -> zero commands, Delta held.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as NavPath
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core.controller import ControllerSettings, ControlOutput, GuidanceController
from ..core.frames import EnuPath, ned_to_enu_position, psi_ned_to_yaw_enu
from ..core.guidance import GuidanceParams, StraightPath
from ..core.route import Route, RouteParams, SeenSamples
from ..core.model import VesselModel, VesselParams
from ..core.plausibility import PlausibilityParams
from ..core.rules import require_bool
from ..core.stability import StabilityParams, StabilitySet
from ..errors import InputError, ParameterError
from ..runend import PlantWatch
from .common import (ERROR, LATCHED_QOS, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK,
                     PUB_QOS, RELIABLE_QOS, WARN, DiagnosticsWatch, RunFailed,
                     OdomCheck, Outputs, Readiness, Trust, diagnostic_array, now_seconds,
                     odometry_state, path_msg, path_points, run_node, stamp_seconds,
                     stamped_record, time_msg)
from .params import (GUIDANCE, LOCKSTEP, PATH, PLAUSIBILITY, ROUTE, STABILITY, TRUSTED, VESSEL,
                     Group, LockstepParams, Meta, NodeParameters, TrustedParams,
                     check_plausibility, check_theorem1, declare_route, finite_positive)

NODE_NAME = 'autopilot'
#: ``output`` values: what the node publishes for the vessel
OUTPUTS = ('commands', 'setpoints', 'both')
#: a single line (no route) is shown on ``guidance/route_active`` as its first this many m
LINE_SHOWN_M = 100.0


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
    output: str = 'commands'
    viz_rate: float = 10.0

    def __post_init__(self) -> None:
        require_bool('clamp_per_step', self.clamp_per_step)
        for name in ('control_rate', 'delta0', 'mu_timeout', 'odom_timeout', 'odom_max_age',
                     'odom_max_future', 'diagnostics_period', 'viz_rate'):
            finite_positive(name, getattr(self, name))
        if not self.frame_id:
            raise ParameterError('frame_id must not be empty')
        if self.trigger not in ('timer', 'odom'):
            raise ParameterError(f"trigger = {self.trigger!r} must be 'timer' or 'odom'")
        if self.output not in OUTPUTS:
            raise ParameterError(f'output = {self.output!r} must be one of {list(OUTPUTS)}')

    @property
    def commands(self) -> bool:
        """Whether cmd/surge, cmd/rudder and cmd/stamped are published."""
        return self.output != 'setpoints'

    @property
    def setpoints(self) -> bool:
        """Whether the heading, yaw-rate and speed setpoints are published."""
        return self.output != 'commands'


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
    'odom_max_future': _M('odometry stamped more than this after the node clock is dropped, s '
                          '(free-running; in lockstep the step odometry is paired by its stamp)',
                          0.0, 3600.0),
    'frame_id': _M('expected odometry header.frame_id', read_only=True),
    'child_frame_id': _M("expected odometry child_frame_id ('' accepts any)", read_only=True),
    'diagnostics_period': _M('period of the /diagnostics status, s (node clock)', 0.01, 3600.0,
                             read_only=True),
    'trigger': _M("'timer': compute at control_rate on the node clock; 'odom': compute on each "
                  'good odometry message, stepping Delta by the stamps (lowest latency; the '
                  'timer then only watches for stale odometry)', read_only=True),
    'output': _M("'commands': cmd/surge, cmd/rudder, cmd/stamped (the paper's autopilot (4)-(5)); "
                 "'setpoints': instead guidance/heading_setpoint (ENU yaw, rad), "
                 'guidance/yaw_rate_setpoint (rad/s) and guidance/speed_setpoint (m/s) for '
                 "another controller (free-running only); 'both'", read_only=True),
    'viz_rate': _M('about how often guidance/los_point is published, Hz (the control rate '
                   'divided down)', 0.001, 1000.0, read_only=True),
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
    route: RouteParams = RouteParams()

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
    path = get(PATH)
    check_plausibility(vessel, plausibility, path)
    lockstep = get(LOCKSTEP)
    if lockstep.enabled and not settings.commands:
        raise ParameterError(
            f'output = {settings.output!r} with lockstep.enabled: lockstep steps the plant on '
            "this node's cmd/stamped; use output 'commands' or 'both', or run free")
    return AutopilotConfig(vessel, guidance, stability, path, settings, lockstep,
                           plausibility, sset, get(TRUSTED), get(ROUTE))


class AutopilotNode(Node):
    """LOS guidance + feedback-linearising autopilot, paper eqs. (4)-(6), Delta from mu."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, [VESSEL, GUIDANCE, STABILITY, PATH, AUTOPILOT,
                                             LOCKSTEP, PLAUSIBILITY, TRUSTED, ROUTE], _build,
                                      live_check=self._live_check,
                                      cli_args=kwargs.get('cli_args'))
        cfg = self._cfg = self._params.config
        #: the route followed (route.waypoints, then guidance/route); None: the path.* line
        self._route: Route | None = declare_route(self, cfg.route)
        st = cfg.stability
        if not cfg.stability_set.delta_in_bounds(cfg.settings.delta0, 0.0):  # start-up only
            raise ParameterError(
                f'delta0 = {cfg.settings.delta0} must lie in [stability.delta1, '
                f'stability.delta2] = [{st.delta1}, {st.delta2}] (11)')
        self._generation = 0
        self._ctl = GuidanceController(VesselModel(cfg.vessel), cfg.guidance, cfg.stability_set,
                                       self._followed(cfg), cfg.settings.delta0,
                                       cfg.controller_settings(), cfg.plausibility)
        self._check = self._odom_check(cfg)
        self._lockstep = cfg.lockstep.enabled
        self._trigger = 'odom' if self._lockstep else cfg.settings.trigger
        self._pending: float | None = None  # lockstep: the stamp whose mu is awaited
        self.odom_dropped = 0
        self._last_drop_reason = ''
        self._last_diag = -math.inf
        self.route_accepted = 0
        self.route_rejected = 0
        self._last_route_rejection = ''
        self._route_problem = ''  # the last rejection, until a route is accepted again
        self._stamped_mu = False  # a guidance/mu_stamped has arrived: guidance/mu is ignored
        self._commands_sent = 0
        s = cfg.settings
        self._viz_every = max(1, int(round(s.control_rate / s.viz_rate)))

        self.out = Outputs(self, LOCKSTEP_PUB_QOS if self._lockstep else PUB_QOS)
        topics: list[tuple[str, type]] = []
        if s.commands:
            topics += [(c.CMD_SURGE, Float64), (c.CMD_RUDDER, Float64),
                       (c.CMD_STAMPED, Float64MultiArray)]
        topics += [(c.DELTA, Float64), (c.CROSS_TRACK, Float64),
                   (c.GUIDANCE_STATE, Float64MultiArray), (c.DIAGNOSTICS, DiagnosticArray),
                   (c.LOS_POINT, PointStamped)]
        if s.setpoints:
            topics += [(c.HEADING_SETPOINT, Float64), (c.YAW_RATE_SETPOINT, Float64),
                       (c.SPEED_SETPOINT, Float64)]
        for topic, typ in topics:
            self.out.add(topic, typ)
        self.out.add(c.ROUTE_ACTIVE, NavPath, LATCHED_QOS)
        tr = cfg.trusted
        self.trust = Trust(self)
        self.trust.clock(tr.plant, self._lockstep)  # (first: Trust.clock)
        odom_sub = self.trust.subscribe(Odometry, c.ODOM, self._on_odom,
                                        LOCKSTEP_QOS if self._lockstep else LATEST_QOS, tr.plant)
        if self._lockstep:
            mu_sub = self.trust.subscribe(Float64MultiArray, c.MU_STAMPED,
                                          self._on_mu_stamped, LOCKSTEP_QOS, tr.planner)
            self.ready = Readiness(self, [odom_sub] + ([mu_sub] if cfg.lockstep.with_planner
                                                       else []),
                                   [self.out.publisher(c.CMD_STAMPED)]
                                   + ([self.out.publisher(c.GUIDANCE_STATE)]
                                      if cfg.lockstep.with_planner else []), self.trust)
        else:
            self.trust.subscribe(Float64MultiArray, c.MU_STAMPED, self._on_mu_stamped,
                                 RELIABLE_QOS, tr.planner)
            self.trust.subscribe(Float64, c.MU, self._on_mu, RELIABLE_QOS, tr.planner)
            self.ready = Readiness(self, [odom_sub], [self.out.publisher(
                c.CMD_SURGE if s.commands else c.HEADING_SETPOINT)], self.trust)
        # a route from another stack's planner or any publisher, from trusted.route only
        # ('' = any publisher): a transient-local reader (a route latched before this node
        # started) and a volatile one (volatile writers: ros2 topic pub, default QoS), a
        # transient-local writer's sample, which reaches both, handled once (SeenSamples)
        self._route_samples = SeenSamples()
        quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
        for qos, events in ((LATCHED_QOS, quiet), (RELIABLE_QOS, None)):
            self.trust.subscribe(NavPath, c.ROUTE, self._on_route_sample, qos, tr.route,
                                 with_sample=True, event_callbacks=events)
        self._publish_route(now_seconds(self))
        self._period = 1.0 / cfg.settings.control_rate
        self._timer = self.create_timer(self._period, self._on_timer)
        #: a status also without steps (no odometry, a lockstep wait, the clock held at 0)
        self.diag_watch = DiagnosticsWatch(self, cfg.settings.diagnostics_period,
                                           lambda: self._diagnostics(now_seconds(self)))
        #: lockstep: the watch on the plant (a stopped or hung plant cuts the run, runend.py)
        self.plant_watch: PlantWatch | None = None
        if self._lockstep:
            self._watch_plant(cfg)

    def _watch_plant(self, cfg: AutopilotConfig) -> None:
        """Lockstep: cut the run when the plant publishes neither a step nor a status for
        ``lockstep.timeout`` wall s (:class:`~los_mpc_guidance.runend.PlantWatch`)."""
        plant = cfg.trusted.plant or 'vessel_plant'
        ns = self.get_namespace().rstrip('/')
        status_name = f'{ns}/{plant}'
        watch = self.plant_watch = PlantWatch(cfg.lockstep.timeout, plant)

        def on_status(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if st.name == status_name:
                    watch.status(time.monotonic(), st.message)

        def check() -> None:
            if watch.check(time.monotonic()) is not None:
                raise RunFailed(watch.cut())
        # the plant's own statuses only (a status of its name from another writer is not life)
        self.trust.subscribe_shared(DiagnosticArray, c.DIAGNOSTICS, on_status, RELIABLE_QOS, plant)
        self.create_timer(min(0.5, max(0.02, cfg.lockstep.timeout / 10.0)), check,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _followed(self, cfg: AutopilotConfig) -> StraightPath | Route:
        """What the controller follows: the route in force, else the ``path.*`` line."""
        return self._route if self._route is not None else cfg.path_ned

    @staticmethod
    def _odom_check(cfg: AutopilotConfig) -> OdomCheck:
        s = cfg.settings
        return OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future,
                         paired_by_stamp=cfg.lockstep.enabled)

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
                              self._followed(cfg), cfg.controller_settings(), cfg.plausibility)
        self._check = self._odom_check(cfg)

    # --- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        if self.plant_watch is not None:
            self.plant_watch.step(stamp_seconds(msg.header.stamp), time.monotonic())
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

    def _on_route_sample(self, msg: NavPath, sample: Any) -> None:
        """A route from either reader of ``guidance/route``, its twin (the other reader's
        copy of a transient-local writer's sample) dropped."""
        if self._route_samples.first(sample):
            self._on_route(msg)

    def _on_route(self, msg: NavPath) -> None:
        """A route on ``guidance/route``: followed from the next step on (leg 0, Delta kept),
        or rejected with the rule it breaks (counted; the route in force goes on)."""
        now = now_seconds(self)
        try:
            route = Route.from_enu_points(path_points(msg), msg.header.frame_id,
                                          self._cfg.route, source=c.ROUTE)
        except InputError as err:
            self.route_rejected += 1
            self._last_route_rejection = self._route_problem = str(err)
            self.get_logger().warning(f'rejected route: {err}; the route in force goes on')
            self._diagnostics(now)
            return
        self._route, self._route_problem = route, ''
        self.route_accepted += 1
        self._ctl.set_route(route)
        self.get_logger().info(f'new route from {c.ROUTE}: {len(route.waypoints)} waypoints, '
                               f'{route.n_legs} legs, {sum(route.lengths):.1f} m')
        self._publish_route(now)
        self._diagnostics(now)

    def _publish_route(self, now: float) -> None:
        """The route followed on ``guidance/route_active`` (a line: its first metres)."""
        if self._route is not None:
            pts = list(self._route.waypoints)
        else:
            line = self._cfg.path_ned
            pts = [line.point(0.0), line.point(LINE_SHOWN_M)]
        self.out.publish(c.ROUTE_ACTIVE, path_msg(pts, now, self._cfg.settings.frame_id))

    def _on_mu(self, msg: Float64) -> None:
        if self._stamped_mu:
            return  # the planner's guidance/mu_stamped carries the same mu, tagged with its leg
        try:
            self._ctl.on_mu(msg.data, now_seconds(self))
        except InputError as err:
            self.get_logger().warning(f'dropped mu: {err}', throttle_duration_sec=2.0)

    def _on_mu_stamped(self, msg: Float64MultiArray) -> None:
        d = msg.data
        if len(d) < 2:
            self._ctl.status.mu_dropped += 1
            return
        stamp, mu = float(d[0]), float(d[1])
        leg: int | None = None
        if len(d) >= 5:
            if not (math.isfinite(d[4]) and d[4] >= 0.0 and d[4] == int(d[4])):
                self._ctl.status.mu_dropped += 1
                return
            leg = int(d[4])
        # free-running: the mu's age counts from its arrival, as with guidance/mu
        t = stamp if self._lockstep else now_seconds(self)
        try:
            self._ctl.on_mu(mu, t, leg)
        except InputError as err:
            self.get_logger().warning(f'dropped mu: {err}', throttle_duration_sec=2.0)
            return
        self._stamped_mu = True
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
        line = self._ctl.path
        self.out.publish(c.GUIDANCE_STATE, stamped_record(
            c.GUIDANCE_STATE, (snap.stamp, snap.delta, snap.mu_prev, snap.cross_track,
                               float(snap.leg), 1.0 if snap.switched else 0.0, snap.y_int,
                               line.x0, line.y0, line.course)))
        # lockstep: at a planner instant, and at a leg switch (the planner ticks at once for
        # the new leg), the commands wait for that instant's mu
        if self._lockstep and self._cfg.lockstep.with_planner and (
                self._ctl.mu_due(now) or snap.switched):
            self._pending = now
            return
        self._command(now)

    def _command(self, now: float) -> None:
        out = self._ctl.control(now)
        self._log_events()
        self._publish(out)
        self._maybe_diagnostics(now)

    def _publish(self, out: ControlOutput) -> None:
        s = self._cfg.settings
        if s.commands:
            self.out.publish(c.CMD_SURGE, Float64(data=out.thrust_u))
            self.out.publish(c.CMD_RUDDER, Float64(data=out.thrust_r))
        self.out.publish(c.DELTA, Float64(data=out.delta + self._period * out.mu_applied))
        if math.isfinite(out.cross_track):
            self.out.publish(c.CROSS_TRACK, Float64(data=out.cross_track))
        if s.setpoints:
            self._publish_setpoints(out)
        self._commands_sent += 1
        if self._commands_sent % self._viz_every == 1 % self._viz_every:
            self._publish_los_point(out)
        if s.commands:  # last: in lockstep the plant steps on as soon as it has this one
            self.out.publish(c.CMD_STAMPED, stamped_record(c.CMD_STAMPED, (
                out.stamp, out.thrust_u, out.thrust_r, out.mu_applied, out.delta)))

    def _publish_setpoints(self, out: ControlOutput) -> None:
        """The LOS reference for another controller: heading psi_d (6) and its rate, in ENU/FLU
        (core/frames.py), and u_d; when the vessel is not commanded (no odometry, the end of
        the route with end_of_route: stop) only a speed setpoint of 0."""
        if out.commanded and math.isfinite(out.psi_d) and math.isfinite(out.psi_d_dot):
            self.out.publish(c.HEADING_SETPOINT, Float64(data=psi_ned_to_yaw_enu(out.psi_d)))
            self.out.publish(c.YAW_RATE_SETPOINT, Float64(data=-out.psi_d_dot))  # FRD -> FLU
            self.out.publish(c.SPEED_SETPOINT, Float64(data=self._cfg.guidance.u_d))
        else:
            self.out.publish(c.SPEED_SETPOINT, Float64(data=0.0))

    def _publish_los_point(self, out: ControlOutput) -> None:
        """The LOS point: Delta ahead of the vessel's projection on the active leg (ENU)."""
        odom = self._ctl.odometry
        if odom is None or not out.commanded:
            return
        line = self._ctl.path
        along, _ = line.errors(odom[0].x, odom[0].y)
        x, y = ned_to_enu_position(*line.point(along + out.delta))
        msg = PointStamped()
        msg.header.frame_id = self._cfg.settings.frame_id
        msg.header.stamp = time_msg(out.stamp)  # type: ignore[assignment]
        msg.point.x, msg.point.y = float(x), float(y)
        self.out.publish(c.LOS_POINT, msg)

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
        if self._route_problem:
            problems.append(f'route rejected: {self._route_problem}')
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
            ('last_odom_drop', self._last_drop_reason or '-'), ('ticks', st.ticks),
            ('leg', self._ctl.leg), ('legs', self._route.n_legs if self._route else 1),
            ('leg_switches', st.leg_switches), ('mu_wrong_leg', st.mu_wrong_leg),
            ('route_finished', st.route_finished), ('y_int', self._ctl.y_int),
            ('route_accepted', self.route_accepted), ('route_rejected', self.route_rejected),
            ('last_route_rejection', self._last_route_rejection or '-')]
        values += self.trust.values()
        values += self.out.counters()
        self.out.publish(c.DIAGNOSTICS, diagnostic_array(self, now, level, message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(AutopilotNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

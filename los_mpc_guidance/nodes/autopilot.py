"""``autopilot``: LOS guidance (6) + the feedback-linearising autopilot (4)-(5), a thin node.

The laws and per-step logic are the core's :class:`~los_mpc_guidance.core.controller.
GuidanceController` (Delta integration with the per-step clamp of Theorem 1, input freshness,
clock jumps), the node's decisions around it :mod:`los_mpc_guidance.core.autopilot_policy`; the
parameters are :mod:`.autopilot_config`, the ROS glue :mod:`.autopilot_io`. It publishes:

- ``cmd/surge`` (T_u, N), ``cmd/rudder`` (T_r, N m, positive turns the bow to starboard),
  ``guidance/delta`` (Delta after this step's mu is applied, m), ``guidance/cross_track_error``
  (the paper's y, m, positive to starboard), as ``Float64``; the stamped records
  ``guidance/state`` (the active leg, its line, the ILOS integral state) and ``cmd/stamped``;
- ``guidance/route_active`` (latched; a single line as its first :data:`LINE_SHOWN_M` m) and
  ``guidance/los_point`` (the LOS point Delta ahead of the vessel's projection, ``viz_rate``);
- with ``output: setpoints`` (or ``both``) ``guidance/heading_setpoint`` (ENU yaw, rad),
  ``guidance/yaw_rate_setpoint`` (rad/s, FLU), ``guidance/speed_setpoint`` (u_d, m/s).

Routes (core/route.py): ``route.waypoints``, or a ``nav_msgs/Path`` on ``guidance/route`` (from
transient-local and volatile writers alike) that replaces the route; a bad one is rejected
(``route_rejected``) and the route in force goes on. In lockstep a leg switch waits for the
planner's mu of that instant, as a planner instant does, so a route run equals its twin.

Triggers: ``timer`` (a step at ``control_rate``), ``odom`` (a step on each good odometry, at its
stamp) and lockstep (like ``odom``; at each multiple of ``lockstep.mu_period`` the commands wait
for that tick's ``guidance/mu_stamped``; a newer odometry ends the wait). Faults: a mu older than
``mu_timeout`` -> mu = 0; bad, stale or implausible odometry (``odom_max_age``,
``odom_max_future``, ``plausibility.*``) is dropped and counted; none for ``odom_timeout`` ->
zero commands, Delta held.
"""

from __future__ import annotations

import math
import time
from typing import Any

from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as NavPath
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core import autopilot_policy as policy
from ..core.controller import ControlOutput, GuidanceController
from ..core.model import VesselModel
from ..core.route import Route
from ..errors import InputError
from ..runend import PlantWatch
from .autopilot_config import GROUPS, build_config, check_delta0, live_check, odom_check
from .autopilot_io import (autopilot_outputs, log_events, point_msg, publish_setpoints,
                           publish_status, subscribe_inputs, subscribe_route, watch_plant)
from .common import (DiagnosticsWatch, Trust, now_seconds, odometry_state, path_msg,
                     path_points, run_node, stamp_seconds, stamped_record)
from .params import NodeParameters, declare_route

NODE_NAME = 'autopilot'
#: a single line (no route) is shown on ``guidance/route_active`` as its first this many m
LINE_SHOWN_M = 100.0


class AutopilotNode(Node):
    """LOS guidance + feedback-linearising autopilot, paper eqs. (4)-(6), Delta from mu."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, GROUPS, build_config,
                                      live_check=lambda cfg: live_check(self._ctl.delta, cfg),
                                      cli_args=kwargs.get('cli_args'))
        cfg = self._cfg = self._params.config
        #: the route followed (route.waypoints, then guidance/route); None: the path.* line
        self._route: Route | None = declare_route(self, cfg.route)
        check_delta0(cfg)
        self._generation = 0
        self._ctl = GuidanceController(VesselModel(cfg.vessel), cfg.guidance, cfg.stability_set,
                                       self._route or cfg.path_ned, cfg.settings.delta0,
                                       cfg.controller_settings(), cfg.plausibility)
        self._check = odom_check(cfg)
        s, tr, self._lockstep = cfg.settings, cfg.trusted, cfg.lockstep.enabled
        self._trigger = 'odom' if self._lockstep else s.trigger
        self._wait = policy.CommandWait()  # lockstep: the stamp whose mu is awaited
        self.counts = policy.AutopilotCounts()
        self._last_diag = float('-inf')
        self._stamped_mu = False  # a guidance/mu_stamped has arrived: guidance/mu is ignored
        self._viz = policy.EveryNth.for_rates(s.control_rate, s.viz_rate)
        self.out = autopilot_outputs(self, s, self._lockstep)
        self.trust = Trust(self)
        self.trust.clock(tr.plant, self._lockstep)  # (first: Trust.clock)
        self.ready = subscribe_inputs(self, self.trust, self.out, cfg, self._on_odom,
                                      self._on_mu_stamped, self._on_mu)
        self._route_samples = subscribe_route(self.trust, tr.route, self._on_route_sample)
        self._publish_route(now_seconds(self))
        self._period = 1.0 / s.control_rate
        self._timer = self.create_timer(self._period, self._on_timer)
        #: a status also without steps (no odometry, a lockstep wait, the clock held at 0)
        self.diag_watch = DiagnosticsWatch(self, s.diagnostics_period,
                                           lambda: self._diagnostics(now_seconds(self)))
        #: lockstep: the watch on the plant (a stopped or hung plant cuts the run, runend.py)
        self.plant_watch: PlantWatch | None = (
            watch_plant(self, self.trust, tr.plant, cfg.lockstep.timeout)
            if self._lockstep else None)

    def _maybe_reconfigure(self) -> None:
        if self._params.generation == self._generation:
            return
        self._generation = self._params.generation
        cfg = self._cfg = self._params.config
        self._ctl.reconfigure(VesselModel(cfg.vessel), cfg.guidance, cfg.stability_set,
                              self._route or cfg.path_ned, cfg.controller_settings(),
                              cfg.plausibility)
        self._check = odom_check(cfg)

    def _on_odom(self, msg: Odometry) -> None:
        if self.plant_watch is not None:
            self.plant_watch.step(stamp_seconds(msg.header.stamp), time.monotonic())
        try:
            state, stamp = odometry_state(msg, now_seconds(self), self._check)
            self._ctl.on_odometry(state, stamp)  # the plausibility gate (core/plausibility.py)
        except InputError as err:
            self.counts.dropped(str(err))
            self.get_logger().warning(f'dropped odometry: {err}', throttle_duration_sec=2.0)
            return
        if self._trigger == 'odom':
            self._wait.on_odometry(stamp)
            self._run(stamp)  # the measurement's own stamp is the control instant

    def _on_timer(self) -> None:
        odom = self._ctl.odometry
        now = now_seconds(self)
        if policy.timer_steps(self._trigger, self._lockstep, None if odom is None else odom[1],
                              now, self._cfg.settings.odom_timeout):
            self._run(now)

    def _on_route_sample(self, msg: NavPath, sample: Any) -> None:
        """A route from either reader of ``guidance/route`` (the other reader's copy of a
        transient-local writer's sample dropped): followed from the next step on (leg 0,
        Delta kept), or rejected with the rule it breaks (counted; the route in force goes on)."""
        if not self._route_samples.first(sample):
            return
        now = now_seconds(self)
        try:
            route = Route.from_enu_points(path_points(msg), msg.header.frame_id,
                                          self._cfg.route, source=c.ROUTE)
        except InputError as err:
            self.counts.rejected(str(err))
            self.get_logger().warning(f'rejected route: {err}; the route in force goes on')
            self._diagnostics(now)
            return
        self._route = route
        self.counts.accepted()
        self._ctl.set_route(route)
        self.get_logger().info(f'new route from {c.ROUTE}: {len(route.waypoints)} waypoints, '
                               f'{route.n_legs} legs, {sum(route.lengths):.1f} m')
        self._publish_route(now)
        self._diagnostics(now)

    def _publish_route(self, now: float) -> None:
        """The route followed on ``guidance/route_active`` (a line: its first metres)."""
        pts = policy.shown_route(self._route, self._cfg.path_ned, LINE_SHOWN_M)
        self.out.publish(c.ROUTE_ACTIVE, path_msg(pts, now, self._cfg.settings.frame_id))

    def _take_mu(self, mu: float, t: float, leg: int | None = None) -> bool:
        try:
            self._ctl.on_mu(mu, t, leg)
        except InputError as err:
            self.get_logger().warning(f'dropped mu: {err}', throttle_duration_sec=2.0)
            return False
        return True

    def _on_mu(self, msg: Float64) -> None:
        if not self._stamped_mu:  # (guidance/mu_stamped carries the same mu, with its leg)
            self._take_mu(msg.data, now_seconds(self))

    def _on_mu_stamped(self, msg: Float64MultiArray) -> None:
        got = policy.decode_mu_stamped(msg.data)
        if got is None:
            self._ctl.status.mu_dropped += 1
            return
        # free-running: the mu's age counts from its arrival, as with guidance/mu
        if not self._take_mu(got.mu, got.stamp if self._lockstep else now_seconds(self),
                             got.leg):
            return
        self._stamped_mu = True
        if self._wait.release(got.stamp):
            self._command(got.stamp)

    #: the controller's and the node's counters
    delta = property(lambda self: self._ctl.delta)
    violations_at_steps = property(lambda self: self._ctl.violations_at_steps)
    ticks = property(lambda self: self._ctl.status.ticks)
    odom_timeouts = property(lambda self: self._ctl.status.odom_timeouts)
    odom_dropped = property(lambda self: self.counts.odom_dropped)
    route_accepted = property(lambda self: self.counts.route_accepted)
    route_rejected = property(lambda self: self.counts.route_rejected)
    _last_drop_reason = property(lambda self: self.counts.last_drop_reason)

    def _run(self, now: float) -> None:
        """One control instant at ``now``: Delta to ``now``, the state record, the commands
        (or, in lockstep at a planner instant or a leg switch, the wait for its mu)."""
        self._maybe_reconfigure()
        snap = self._ctl.advance(now)
        log_events(self.get_logger(), self._ctl.status.take_events())
        if snap is None:
            return
        self.out.publish(c.GUIDANCE_STATE, stamped_record(
            c.GUIDANCE_STATE, policy.state_record(snap, self._ctl.path)))
        if policy.waits_for_mu(self._lockstep, self._cfg.lockstep.with_planner,
                               self._ctl.mu_due(now), snap.switched):
            self._wait.hold(now)
            return
        self._command(now)

    def _command(self, now: float) -> None:
        out = self._ctl.control(now)
        log_events(self.get_logger(), self._ctl.status.take_events())
        self._publish(out)
        if policy.status_due(now, self._last_diag, self._cfg.settings.diagnostics_period):
            self._diagnostics(now)

    def _publish(self, out: ControlOutput) -> None:
        s, pub = self._cfg.settings, self.out.publish
        if s.commands:
            pub(c.CMD_SURGE, Float64(data=out.thrust_u))
            pub(c.CMD_RUDDER, Float64(data=out.thrust_r))
        pub(c.DELTA, Float64(data=policy.delta_after(out, self._period)))
        if math.isfinite(out.cross_track):
            pub(c.CROSS_TRACK, Float64(data=out.cross_track))
        if s.setpoints:
            publish_setpoints(pub, out, self._cfg.guidance.u_d, policy.setpoints_usable(out))
        odom = self._ctl.odometry
        if self._viz() and odom is not None and out.commanded:
            pub(c.LOS_POINT, point_msg(policy.los_point(self._ctl.path, odom[0].x, odom[0].y,
                                                        out.delta), out.stamp, s.frame_id))
        if s.commands:  # last: in lockstep the plant steps on as soon as it has this one
            pub(c.CMD_STAMPED, stamped_record(c.CMD_STAMPED, (
                out.stamp, out.thrust_u, out.thrust_r, out.mu_applied, out.delta)))

    def _diagnostics(self, now: float) -> None:
        self._last_diag = now
        self.diag_watch.sent()
        publish_status(self, self.out, self.trust, now, *policy.status(
            self._ctl, self.counts, self._route.n_legs if self._route else 1))


def main(args: list[str] | None = None) -> int:
    return run_node(AutopilotNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

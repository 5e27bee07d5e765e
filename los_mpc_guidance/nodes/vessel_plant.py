"""``vessel_plant``: the simulated vessel, a thin node over the core's :class:`Plant`.

:class:`~los_mpc_guidance.core.plant.Plant` integrates the 3-DOF model (1)-(2) at ``dt``; the
node publishes ``odom`` (nav_msgs/Odometry, pose ENU, twist FLU relative to the water,
REP-103/105, core/frames.py) at ``odom_rate`` and takes ``cmd/surge`` (T_u, N) and
``cmd/rudder`` (T_r, N m) through :class:`~los_mpc_guidance.core.plant.CommandHold` (stale -> 0,
NaN/inf dropped, saturated and counted). ``noise.*`` (:mod:`~los_mpc_guidance.core.navigation`):
seeded noise on the published odometry, a rate of its own, latency, dropouts (the state stays
exact; lockstep takes noise only). Parameters: nodes/plant_params.py.

Time: with ``publish_clock: false`` the plant follows its node clock; with ``true`` it *is* the
clock, free-running or in lockstep, behind a start barrier. When it steps, waits, names a node
that does not answer, refuses, cuts or ends the run is the ROS-free
:class:`~los_mpc_guidance.core.stepper.Stepper`'s; this node turns timers, topics and the graph
into its events, and its actions into integration, publishes, statuses, log lines and exits.
"""

from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core import frames, timebase
from ..core import stepper as st
from ..core.navigation import Navigation
from ..core.plant import CommandHold
from ..errors import InputError
from ..runend import fmt_s
from .common import (LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, PROGRESS_QOS, PUB_QOS,
                     READY_SUB_QOS, DiagnosticsWatch, NodeFinished, Outputs, RunFailed,
                     RunRefused, Seconds, Trust, diagnostic_array, now_seconds, run_node, time_msg,
                     wait_for_acks)
from .hull import HullOutput
from .params import NodeParameters
from .plant_io import mode_line, odometry_msg
from .plant_params import GROUPS, build, current_ned, make_plant

NODE_NAME = 'vessel_plant'


class VesselPlant(Node):
    """Simulated vessel: commands in, odometry (and optionally /clock) out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self, GROUPS, build, cli_args=kwargs.get('cli_args'))
        cfg = self._params.config
        s, ls, tr = cfg.settings, cfg.lockstep, cfg.trusted
        self._settings = s
        self.sched = st.Stepper.of(s, ls, own_name=self.get_name(), start=time.monotonic(),
                                   publishers=self._writers_of)
        self.signal_note = self.sched.signal_note  # the end line after SIGINT/SIGTERM
        self.plant = make_plant(cfg)
        #: the navigation: noise, rate, latency, dropouts of the published odometry (none by
        #: default: each step publishes its own state)
        self.noise = Navigation(cfg.noise, timebase.period_ns(cfg.settings.odom_rate))
        self.hold = CommandHold(s.cmd_timeout, limits=(cfg.vessel.max_thrust_u,
                                                       cfg.vessel.max_thrust_r))
        self._generation = 0
        self._last_diag = -math.inf
        self.out = Outputs(self, LOCKSTEP_PUB_QOS if ls.enabled else PUB_QOS)
        self.out.add(c.ODOM, Odometry)
        self.out.add(c.DIAGNOSTICS, DiagnosticArray)
        self.hull = HullOutput(self.out, cfg.hull, s.odom_rate, s.frame_id)
        # a second node of a stack node's name (trusted, awaited or this one) ends the run
        self.trust = Trust(self, stack=(self.sched.wait_ready | self.sched.wait_nodes
                                        | {tr.planner, tr.autopilot, tr.plant}),
                           fatal=True, started=lambda: self.sched.started)
        self.trust.subscribe(Float64, c.CMD_SURGE, lambda m: self._on_cmd('surge', m),
                             LATEST_QOS, tr.autopilot)
        self.trust.subscribe(Float64, c.CMD_RUDDER, lambda m: self._on_cmd('rudder', m),
                             LATEST_QOS, tr.autopilot)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        if s.publish_clock:
            self.out.add(c.CLOCK, ClockMsg)
            self.trust.clock(tr.plant, ls.enabled)
            if self.sched.wait_ready:
                self.trust.subscribe_ready(lambda m: self._poll(st.Announced(m.data)),
                                           READY_SUB_QOS)
            if ls.enabled:
                self._cmd_sub = self.trust.subscribe(
                    Float64MultiArray, c.CMD_STAMPED,
                    lambda m: self._poll(st.Commands.of(m.data)), LOCKSTEP_QOS, tr.autopilot)
                self._mu_sub = self.trust.subscribe(
                    Float64MultiArray, c.MU_STAMPED, lambda m: self._poll(st.Mu.of(m.data)),
                    LOCKSTEP_QOS, tr.planner)
                if self.sched.records:
                    self.trust.subscribe(Float64, c.RECORDED_UP_TO,
                                         lambda m: self._poll(st.Recorded(float(m.data))),
                                         PROGRESS_QOS, st.RECORDER)
            period = 0.05 if ls.enabled else self.sched.free_period  # the watch, or a step
            self._timer = self.create_timer(period, self._tick, clock=self._steady)
        else:
            self._follow = st.FollowClock(s.dt, now_seconds(self))
            self._timer = self.create_timer(1.0 / s.odom_rate, self._tick_follow)
        #: a status also while nothing steps (the start barrier, a lockstep wait, a stalled
        #: node clock)
        self.diag_watch = DiagnosticsWatch(self, s.diagnostics_period, self._idle_diagnostics)
        self.get_logger().info(mode_line(s, ls.enabled))

    def sim_time(self) -> float:
        """Simulated time of the state, s (the node clock unless publishing /clock)."""
        return self.sched.sim_time if self._settings.publish_clock else now_seconds(self)

    # --- ROS events -> the scheduler --------------------------------------------------------
    def _writers_of(self, topic: str) -> list[str]:
        return [i.node_name for i in
                self.get_publishers_info_by_topic(self.resolve_topic_name(topic))]

    def _graph(self) -> st.Graph:
        """What the start barrier waits on, from the graph."""
        pub = self.out.publisher(c.ODOM)
        n, subs = (self.count_subscribers(pub.topic_name),
                   self.get_subscriptions_info_by_topic(pub.topic_name))
        present = frozenset(i.node_name for i in subs)
        if not self.sched.lockstep:
            return st.Graph(n, present)
        return st.Graph(n, present, pub.get_subscription_count(),
                        self._cmd_sub.get_publisher_count(), self._mu_sub.get_publisher_count(),
                        tuple(self.trust.unnamed_topics()), self.trust.with_gid)

    def _tick(self) -> None:
        self._poll(*([self._graph()] if self.sched.waiting else []), st.Tick())

    def _tick_follow(self) -> None:
        self._do(self.sched.follow(self._follow, now_seconds(self)))

    def _poll(self, *events: st.Event) -> None:
        self._do(self.sched.poll(time.monotonic(), events))

    # --- the scheduler's actions -> ROS -------------------------------------------------------
    def _do(self, actions: list[st.Action]) -> None:
        for a in actions:
            match a:
                case st.Log('info', text):  # (rclpy: one severity per call site)
                    self.get_logger().info(text)
                case st.Log('warning', text):
                    self.get_logger().warning(text)
                case st.Log(_, text):
                    self.get_logger().error(text)
                case st.Integrate(thrust, t, steps):
                    thrust = self.hold.thrust(t)[0] if thrust is None else thrust
                    self._maybe_reconfigure()
                    self.plant.advance_steps(steps, thrust)
                case st.Publish(t, status, clock):
                    if clock:
                        self.out.publish(c.CLOCK, ClockMsg(clock=time_msg(t)))
                    self._publish_odom(t)
                    if status and not (0.0 <= t - self._last_diag
                                       < self._settings.diagnostics_period):
                        self._diagnostics(t)  # (a clock jump back: a status at once)
                case st.Status(t, waiting, error):
                    self._diagnostics(t, waiting, error)
                case st.CheckImpostors():
                    self.trust.check_impostors()
                case st.FreeRun(period):
                    self.destroy_timer(self._timer)
                    self._timer = self.create_timer(period, self._tick, clock=self._steady)
                case st.Finish(text, wait):
                    self._finish(text, wait)
                case st.Refuse(text) | st.Cut(text):
                    self._timer.cancel()
                    raise (RunRefused if isinstance(a, st.Refuse) else RunFailed)(text)

    def _finish(self, text: str, wait: float) -> None:
        self._timer.cancel()
        self._diagnostics(self.sim_time(), done=True)  # the last status: the watch on the
        # plant (runend.PlantWatch) ends here
        if not wait_for_acks([self.out.publisher(t) for t in self.out.topics], wait):
            self.get_logger().warning(f'a reader did not acknowledge the last samples within '
                                      f'{fmt_s(wait)} s (a reader that was killed?): '
                                      f'stopping anyway')
        raise NodeFinished(text)

    # --- physics ---------------------------------------------------------------------------
    def _maybe_reconfigure(self) -> None:
        if self._params.generation != self._generation:  # live change (current, cmd_timeout)
            self._generation = self._params.generation
            cfg = self._params.config
            self._settings = cfg.settings
            self.hold.timeout = self.sched.cmd_timeout = cfg.settings.cmd_timeout
            self.plant.current_ned = current_ned(cfg.current)

    def _on_cmd(self, key: str, msg: Float64) -> None:
        try:
            self.hold.put(key, msg.data, self.sim_time())
        except InputError as err:
            self.get_logger().warning(f'dropped a {err}', throttle_duration_sec=2.0)

    @property
    def cmd_dropped(self) -> int:
        return self.hold.dropped

    # --- output ----------------------------------------------------------------------------
    def state_ned(self) -> Any:
        """``[x, y, psi, u, v, r]`` NED/FRD (a copy)."""
        return self.plant.state.copy()

    def _publish_odom(self, t: float) -> None:
        """The odometry of the state at ``t`` (s): the one place odometry is published."""
        t_ns = timebase.seconds_ns(t)
        for stamp_ns, meas in self.noise.step(t_ns, self.plant.state):
            msg = odometry_msg(frames.odometry_fields(meas),
                               t if stamp_ns == t_ns else timebase.ns_seconds(stamp_ns),
                               self._settings.frame_id, self._settings.child_frame_id)
            self.out.publish(c.ODOM, msg)
        self.hull.on_odometry(self.plant.state, time_msg(t))

    def _idle_diagnostics(self) -> None:
        """The steady fallback: a status with what holds the plant, if anything."""
        waiting = self.sched.idle_waiting()
        if waiting is not None:
            self._diagnostics(self.sim_time(), waiting=waiting)

    def _diagnostics(self, t: float, waiting: str = '', error: bool = False,
                     done: bool = False) -> None:
        self._last_diag = t
        self.diag_watch.sent()
        stale = [] if self.sched.lockstep_on else self.hold.stale()
        lvl, msg = st.plant_status(t, waiting, stale, self.sched.ticks > 0,
                                   self.trust.problems(), error, done)
        values: list[tuple[str, object]] = [
            ('sim_time', Seconds(t)), ('ticks', self.sched.ticks),
            ('cmd_timeouts', self.hold.timeouts),
            ('cmd_dropped', self.hold.dropped + self.sched.gate.dropped),
            ('cmd_saturated', self.hold.saturated), ('thrust_saturated', self.plant.saturated),
            ('thrust_surge', self.hold.value('surge')),
            ('thrust_rudder', self.hold.value('rudder')), ('waiting_for', waiting or '-')]
        values += self.trust.values() + self.out.counters()
        self.out.publish(c.DIAGNOSTICS, diagnostic_array(self, t, lvl, msg, values))

    def _thrust_value(self, key: str) -> float:
        return self.hold.value(key)


def main(args: list[str] | None = None) -> int:
    return run_node(VesselPlant, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

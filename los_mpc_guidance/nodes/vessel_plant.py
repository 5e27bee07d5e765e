"""``vessel_plant``: the simulated Cybership II, the full 3-DOF model (1)-(2) of the core.

Integrates ``plant_rhs`` (core/model.py) at a fixed step ``dt`` (default the paper's 0.005 s,
Euler) and publishes ``odom`` (nav_msgs/Odometry, ``odom`` -> ``base_link``, pose ENU, twist
FLU, REP-103/105; converted in core/frames.py) at ``odom_rate``. Subscribes to ``cmd/surge``
(T_u, N) and ``cmd/rudder`` (T_r, N m, the paper's B-matrix input; positive turns the bow to
starboard); a command older than ``cmd_timeout`` is replaced by 0 with a warning, a NaN/inf
command is dropped. The twist is the velocity relative to the water (nu of the model); with the
default zero ``current`` it is also the velocity over ground.

Time. With ``publish_clock: false`` the plant follows its node clock (honours
``use_sim_time``): every tick it integrates the elapsed node-clock time in whole ``dt`` steps and
stamps with the node clock. With ``publish_clock: true`` the plant *is* the clock: a steady
(wall) timer ticks every ``1 / (odom_rate * real_time_factor)`` s, each tick integrates exactly
``1 / odom_rate`` simulated seconds, publishes ``/clock`` and then ``odom``, both stamped with the
simulated time (starting at 0); the other nodes run with ``use_sim_time: true``. The simulated
clock thus advances in steps of ``1 / odom_rate`` (other nodes' timers get that resolution).
``wait_for_subscribers: N`` and ``wait_for_nodes: "autopilot,mpc_planner"`` hold simulated time
at 0 (publishing ``/clock`` 0 and the initial odometry) until ``odom`` has N subscribers and
each named node subscribes to it, or ``wait_timeout`` (wall s) has passed, so a whole stack
starts from the same instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from ..core import frames
from ..core.integrators import STEPPERS
from ..core.model import VesselModel, VesselParams, plant_rhs
from ..errors import ParameterError
from .common import (LATEST_QOS, OK, PUB_QOS, WARN, NodeFinished, diagnostic_array, now_seconds,
                     run_node, time_msg)
from .params import VESSEL, Group, Meta, NodeParameters, finite_nonneg, finite_positive

NODE_NAME = 'vessel_plant'


@dataclass(frozen=True)
class PlantSettings:
    """The plant node's own settings (s, Hz)."""

    dt: float = 0.005
    integrator: str = 'euler'
    odom_rate: float = 50.0
    cmd_timeout: float = 0.5
    publish_clock: bool = False
    real_time_factor: float = 1.0
    wait_for_subscribers: int = 0
    wait_for_nodes: str = ''
    wait_timeout: float = 30.0
    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    diagnostics_period: float = 1.0
    duration: float = 0.0

    def __post_init__(self) -> None:
        finite_nonneg('duration', self.duration)
        for name in ('dt', 'odom_rate', 'cmd_timeout', 'real_time_factor', 'diagnostics_period',
                     'wait_timeout'):
            finite_positive(name, getattr(self, name))
        if self.integrator not in STEPPERS:
            raise ParameterError(
                f'integrator = {self.integrator!r} must be one of {sorted(STEPPERS)}')
        n = 1.0 / (self.odom_rate * self.dt)
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ParameterError(
                f'odom_rate = {self.odom_rate} Hz: the odometry period 1/odom_rate must be a whole '
                f'number of integration steps dt = {self.dt} s')
        if self.real_time_factor != 1.0 and not self.publish_clock:
            raise ParameterError(
                f'real_time_factor = {self.real_time_factor} needs publish_clock: true (the plant '
                'can only run faster than real time as the /clock source)')
        if self.wait_for_subscribers < 0:
            raise ParameterError(f'wait_for_subscribers = {self.wait_for_subscribers} must be >= 0')
        if not self.frame_id or not self.child_frame_id:
            raise ParameterError('frame_id and child_frame_id must not be empty')

    @property
    def steps_per_tick(self) -> int:
        return int(round(1.0 / (self.odom_rate * self.dt)))


@dataclass(frozen=True)
class InitialState:
    """Initial pose (odom, ENU: m, rad) and body velocity (FLU: m/s, rad/s)."""

    x: float = 0.0
    y: float = -4.0
    yaw: float = 0.0
    u: float = 0.2
    v: float = 0.0
    r: float = 0.0

    def __post_init__(self) -> None:
        for name in ('x', 'y', 'yaw', 'u', 'v', 'r'):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f'initial.{name} = {getattr(self, name)!r} must be finite')


@dataclass(frozen=True)
class Current:
    """Constant, irrotational ocean current in odom (ENU), m/s."""

    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        for name in ('x', 'y'):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f'current.{name} = {getattr(self, name)!r} must be finite')


_M = Meta
PLANT = Group('', PlantSettings, {
    'dt': _M('integration step of the plant, s (paper: 0.005)', 1e-5, 1.0, read_only=True),
    'integrator': _M("plant integrator: 'euler' (paper) or 'rk4'", read_only=True),
    'odom_rate': _M('odometry rate, Hz (1/odom_rate must be a multiple of dt); with '
                    'publish_clock also the /clock rate in simulated time', 0.1, 1000.0,
                    read_only=True),
    'cmd_timeout': _M('a command older than this is replaced by 0 (with a warning), s',
                      0.0, 3600.0),
    'publish_clock': _M('publish /clock and be the time source of the stack', read_only=True),
    'real_time_factor': _M('simulated seconds per wall second (needs publish_clock)', 0.01,
                           1000.0, read_only=True),
    'wait_for_subscribers': _M('with publish_clock: hold simulated time at 0 until odom has this '
                               'many subscribers (0: start at once)', 0, 100, read_only=True),
    'wait_for_nodes': _M('with publish_clock: hold simulated time at 0 until each of these nodes '
                         '(comma-separated names, e.g. "autopilot,mpc_planner") subscribes to odom',
                         read_only=True),
    'wait_timeout': _M('give up waiting for subscribers after this long (wall clock), s',
                       0.0, 3600.0, read_only=True),
    'frame_id': _M('odometry header.frame_id (REP-105 odom frame, ENU)', read_only=True),
    'child_frame_id': _M('odometry child_frame_id (REP-105 base_link, FLU)', read_only=True),
    'diagnostics_period': _M('period of the /diagnostics status, s (node/simulated time)',
                             0.01, 3600.0, read_only=True),
    'duration': _M('stop (exit 0) after this much simulated time, s; 0 runs until stopped',
                   0.0, 1e9, read_only=True),
})
INITIAL = Group('initial', InitialState, {
    'x': _M('initial odom x (east), m', read_only=True),
    'y': _M('initial odom y (north), m', read_only=True),
    'yaw': _M('initial yaw, rad, ENU (counter-clockwise from odom +x)', read_only=True),
    'u': _M('initial surge speed (forward), m/s', read_only=True),
    'v': _M('initial sway speed, FLU (positive to the left), m/s', read_only=True),
    'r': _M('initial yaw rate, FLU (positive counter-clockwise), rad/s', read_only=True),
})
CURRENT = Group('current', Current, {
    'x': _M('ocean current, odom x (east) component, m/s'),
    'y': _M('ocean current, odom y (north) component, m/s'),
})


@dataclass(frozen=True)
class PlantConfig:
    vessel: VesselParams
    settings: PlantSettings
    initial: InitialState
    current: Current


class VesselPlant(Node):
    """Simulated vessel: commands in, odometry (and optionally /clock) out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(
            self, [VESSEL, PLANT, INITIAL, CURRENT],
            lambda get: PlantConfig(get(VESSEL), get(PLANT), get(INITIAL), get(CURRENT)))
        cfg = self._params.config
        s = self._settings = cfg.settings
        self._model = VesselModel(cfg.vessel)
        self._step = STEPPERS[s.integrator]
        self._current_ned = self._current_of(cfg.current)
        ini = cfg.initial
        x, y = frames.enu_to_ned_position(ini.x, ini.y)
        u, v, r = frames.flu_to_frd_velocity(ini.u, ini.v, ini.r)
        self._state = np.array([x, y, frames.yaw_enu_to_psi_ned(ini.yaw), u, v, r])
        self._cmd: dict[str, tuple[float, float] | None] = {'surge': None, 'rudder': None}
        self._stale = {'surge': True, 'rudder': True}
        self.cmd_timeouts = 0
        self.cmd_dropped = 0
        self.ticks = 0
        self._generation = 0

        self._odom_pub = self.create_publisher(Odometry, 'odom', PUB_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', PUB_QOS)
        self.create_subscription(Float64, 'cmd/surge', lambda m: self._on_cmd('surge', m),
                                 LATEST_QOS)
        self.create_subscription(Float64, 'cmd/rudder', lambda m: self._on_cmd('rudder', m),
                                 LATEST_QOS)
        period = 1.0 / s.odom_rate
        if s.publish_clock:
            self._clock_pub = self.create_publisher(ClockMsg, '/clock', PUB_QOS)
            self._sim_t = 0.0
            self._wait_nodes = {n.strip() for n in s.wait_for_nodes.split(',') if n.strip()}
            self._waiting = s.wait_for_subscribers > 0 or bool(self._wait_nodes)
            self._steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._wait_start = self._steady.now().nanoseconds * 1e-9
            self._timer = self.create_timer(period / s.real_time_factor, self._tick_clock,
                                            clock=self._steady)
        else:
            self._last_t = self._t0 = now_seconds(self)
            self._carry = 0.0
            self._timer = self.create_timer(period, self._tick_follow)
        self._last_diag = -math.inf
        self.get_logger().info(
            f'plant: dt={s.dt} s ({s.integrator}), odom {s.odom_rate} Hz, '
            + (f'publishing /clock at x{s.real_time_factor}' if s.publish_clock
               else 'following the node clock'))

    @staticmethod
    def _current_of(c: Current) -> tuple[float, float] | None:
        if c.x == 0.0 and c.y == 0.0:
            return None
        return frames.enu_to_ned_position(c.x, c.y)

    # --- time ------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Simulated time of the state, s (the node clock unless publishing /clock)."""
        return self._sim_t if self._settings.publish_clock else now_seconds(self)

    def _tick_clock(self) -> None:
        s = self._settings
        if self._waiting:
            topic = self._odom_pub.topic_name
            n = self.count_subscribers(topic)
            present = {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}
            missing = sorted(self._wait_nodes - present)
            waited = self._steady.now().nanoseconds * 1e-9 - self._wait_start
            ready = n >= s.wait_for_subscribers and not missing
            if ready or waited > s.wait_timeout:
                self._waiting = False
                if not ready:
                    self.get_logger().warning(
                        f'starting after {waited:.1f} s with {n} of {s.wait_for_subscribers} '
                        f'odom subscribers; missing nodes: {missing}')
                else:
                    self.get_logger().info(f'{n} odom subscribers ({", ".join(sorted(present))}):'
                                           ' simulated time starts')
            self._clock_pub.publish(ClockMsg(clock=time_msg(self._sim_t)))
            self._publish_odom(self._sim_t)
            return
        self._advance(s.steps_per_tick, self._sim_t)
        self._sim_t = (self.ticks + 1) * (1.0 / s.odom_rate)
        self.ticks += 1
        self._clock_pub.publish(ClockMsg(clock=time_msg(self._sim_t)))
        self._publish_odom(self._sim_t)
        self._maybe_diagnostics(self._sim_t)
        self._maybe_finish(self._sim_t)

    def _tick_follow(self) -> None:
        t = now_seconds(self)
        elapsed = t - self._last_t
        self._last_t = t
        if elapsed < 0.0:  # the clock jumped back (sim time reset): keep the state, restart
            self._carry = 0.0
            elapsed = 0.0
        dt = self._settings.dt
        total = min(self._carry + elapsed, 1.0)  # at most 1 s of catch-up after a stall
        n = int(total / dt + 1e-9)
        self._carry = total - n * dt
        self._advance(n, t)
        self.ticks += 1
        self._publish_odom(t)
        self._maybe_diagnostics(t)
        self._maybe_finish(t - self._t0)

    def _maybe_finish(self, elapsed: float) -> None:
        d = self._settings.duration
        if d > 0.0 and elapsed >= d - 1e-9:
            self._timer.cancel()
            raise NodeFinished(f'simulated {elapsed:.3f} s (duration = {d} s): stopping')

    # --- physics ---------------------------------------------------------------------------
    def _thrust(self, t: float) -> tuple[float, float]:
        out = []
        for key in ('surge', 'rudder'):
            c = self._cmd[key]
            fresh = c is not None and t - c[1] <= self._settings.cmd_timeout
            if not fresh and not self._stale[key]:
                self.cmd_timeouts += 1
                self.get_logger().warning(
                    f'cmd/{key} older than cmd_timeout = {self._settings.cmd_timeout} s: using 0',
                    throttle_duration_sec=2.0)
            self._stale[key] = not fresh
            out.append(c[0] if fresh and c is not None else 0.0)
        return out[0], out[1]

    def _advance(self, n_steps: int, t: float) -> None:
        if self._params.generation != self._generation:  # live change (current, cmd_timeout)
            self._generation = self._params.generation
            self._settings = self._params.config.settings
            self._current_ned = self._current_of(self._params.config.current)
        thrust = self._thrust(t)
        current = self._current_ned
        model = self._model
        dt = self._settings.dt
        for _ in range(n_steps):
            self._state = self._step(
                lambda xv: np.asarray(plant_rhs(model, xv, thrust, current)), self._state, dt)

    def _on_cmd(self, key: str, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.cmd_dropped += 1
            self.get_logger().warning(f'dropped a non-finite cmd/{key} ({msg.data})',
                                      throttle_duration_sec=2.0)
            return
        self._cmd[key] = (float(msg.data), self.sim_time())

    # --- output ----------------------------------------------------------------------------
    def state_ned(self) -> np.ndarray:
        """``[x, y, psi, u, v, r]`` NED/FRD (a copy)."""
        return self._state.copy()

    def _publish_odom(self, t: float) -> None:
        x, y, psi, u, v, r = (float(c) for c in self._state)
        msg = Odometry()
        msg.header.stamp = time_msg(t)
        msg.header.frame_id = self._settings.frame_id
        msg.child_frame_id = self._settings.child_frame_id
        xe, ye = frames.ned_to_enu_position(x, y)
        msg.pose.pose.position.x, msg.pose.pose.position.y = xe, ye
        q = frames.yaw_to_quaternion(frames.psi_ned_to_yaw_enu(psi))
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        uf, vf, rf = frames.frd_to_flu_velocity(u, v, r)
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = uf, vf
        msg.twist.twist.angular.z = rf
        self._odom_pub.publish(msg)

    def _maybe_diagnostics(self, t: float) -> None:
        if t - self._last_diag < self._settings.diagnostics_period:
            return
        self._last_diag = t
        stale = [k for k, v in self._stale.items() if v]
        level = WARN if stale and self.ticks > 0 else OK
        msg = ('no fresh command on ' + ', '.join(f'cmd/{k}' for k in stale) + ' (using 0)'
               if stale else 'running')
        self._diag_pub.publish(diagnostic_array(self, t, level, msg, [
            ('sim_time', t), ('ticks', self.ticks), ('cmd_timeouts', self.cmd_timeouts),
            ('cmd_dropped', self.cmd_dropped), ('thrust_surge', self._thrust_value('surge')),
            ('thrust_rudder', self._thrust_value('rudder')),
        ]))

    def _thrust_value(self, key: str) -> float:
        c = self._cmd[key]
        return 0.0 if c is None or self._stale[key] else c[0]


def main(args: list[str] | None = None) -> int:
    return run_node(VesselPlant, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

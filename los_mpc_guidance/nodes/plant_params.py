"""The ``vessel_plant`` node's parameters: its own settings, the initial state, the current and
the odometry noise (declared by :class:`~.params.NodeParameters`, described in
docs/parameters.md), and the check that the start lies inside the odometry gate."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..core import frames
from ..core.integrators import STEPPERS
from ..core.model import VesselModel, VesselParams
from ..core import timebase
from ..core.navigation import Navigation, check_lockstep
from ..core.noise import NoiseParams, check_noise_gate
from ..core.plant import Plant
from ..core.plausibility import (PlausibilityParams, check_current, check_point, check_state,
                                 check_vessel)
from ..core.rules import TURN, finite_angle, require_bool
from ..errors import ParameterError
from ..hull_marker import HullParams
from .hull import HULL
from .params import (LOCKSTEP, PLAUSIBILITY, TRUSTED, VESSEL, Group, LockstepParams, Meta,
                     TrustedParams, finite_nonneg, finite_positive)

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
    wait_for_ready: str = ''
    wait_timeout: float = 30.0
    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    diagnostics_period: float = 1.0
    duration: float = 0.0

    def __post_init__(self) -> None:
        require_bool('publish_clock', self.publish_clock)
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
    """Initial pose (odom, ENU: m, rad) and body velocity (FLU: m/s, rad/s).

    Each finite, ``yaw`` within one turn either way (:func:`~..core.rules.finite_angle`); the
    node also asks for a state its own odometry gate accepts (:func:`check_initial`).
    """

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
        finite_angle('initial.yaw', self.yaw)


def check_initial(vessel: VesselParams, initial: InitialState, current: Current,
                  plausibility: PlausibilityParams) -> None:
    """The plant's start and current inside the odometry gate of ``plausibility`` (the same
    ``plausibility.*`` the autopilot and the planner apply, shared under ``/**``): ``initial.x,
    y`` within ``max_position``, the initial speed within ``max_speed`` and ``|initial.r|``
    within ``max_yaw_rate``, and ``|current|`` within ``max_speed`` minus the vessel's top
    speed (core/plausibility.py). Raises :class:`ParameterError` naming the rule."""
    check_vessel(vessel, plausibility)
    check_point('initial.x, initial.y', initial.x, initial.y, plausibility)
    check_state('initial', initial.u, initial.v, initial.r, plausibility)
    check_current('current', current.x, current.y, vessel, plausibility)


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
    'wait_for_ready': _M('with publish_clock: hold simulated time at 0 until each of these nodes '
                         '(comma-separated, e.g. "autopilot,mpc_planner,mcap_recorder") has '
                         'announced ready on stack/ready', read_only=True),
    'wait_timeout': _M('give up waiting for subscribers after this long (wall clock), s, and '
                       'start; a recorded run (mcap_recorder in wait_for_ready) is refused (exit '
                       '2) instead once the barrier has made no progress for this long',
                       0.0, 3600.0, read_only=True),
    'frame_id': _M('odometry header.frame_id (REP-105 odom frame, ENU)', read_only=True),
    'child_frame_id': _M('odometry child_frame_id (REP-105 base_link, FLU)', read_only=True),
    'diagnostics_period': _M('period of the /diagnostics status, s (node/simulated time)',
                             0.01, 3600.0, read_only=True),
    'duration': _M('stop (exit 0) after this much simulated time, s; 0 runs until stopped',
                   0.0, 1e9, read_only=True),
})
INITIAL = Group('initial', InitialState, {
    'x': _M('initial odom x (east), m (|x| <= plausibility.max_position)', read_only=True),
    'y': _M('initial odom y (north), m (|y| <= plausibility.max_position)', read_only=True),
    'yaw': _M('initial yaw, rad, ENU (counter-clockwise from odom +x), in [-2 pi, 2 pi]',
              -TURN, TURN, read_only=True),
    'u': _M('initial surge speed (forward), m/s (sqrt(u^2 + v^2) <= plausibility.max_speed)',
            read_only=True),
    'v': _M('initial sway speed, FLU (positive to the left), m/s', read_only=True),
    'r': _M('initial yaw rate, FLU (positive counter-clockwise), rad/s (|r| <= '
            'plausibility.max_yaw_rate)', read_only=True),
})
CURRENT = Group('current', Current, {
    'x': _M('ocean current, odom x (east) component, m/s (its speed <= plausibility.max_speed '
            '- vessel.max_thrust_u / vessel.d11)'),
    'y': _M('ocean current, odom y (north) component, m/s'),
})
NOISE = Group('noise', NoiseParams, {
    'position_std': _M('odometry position noise, standard deviation per axis, m (0: none; '
                       'plausibility.jump_tolerance must be >= 8 x it; core/noise.py)', 0.0,
                       1000.0, read_only=True),
    'heading_std': _M('odometry heading noise, standard deviation, rad (0: none; <= 30 deg)',
                      0.0, 0.5236, read_only=True),
    'seed': _M('seed of the odometry noise: the draw of each odometry is a function of the '
               'seed and its stamp, so a run repeats, and equals its headless twin', 0,
               2**31 - 1, read_only=True),
    'u_std': _M('odometry surge speed noise, standard deviation, m/s (0: none)', 0.0, 100.0,
                read_only=True),
    'v_std': _M('odometry sway speed noise, standard deviation, m/s (0: none)', 0.0, 100.0,
                read_only=True),
    'r_std': _M('odometry yaw rate noise, standard deviation, rad/s (0: none; <= 30 deg/s)',
                0.0, 0.5236, read_only=True),
    'rate': _M('odometry sample rate of the navigation, Hz (0: every odometry step; its period '
               'a whole number of steps of 1/odom_rate; lockstep: 0 or odom_rate; '
               'core/navigation.py)', 0.0, 1000.0, read_only=True),
    'latency': _M('odometry latency: a sample stamped at its time is published this much later '
                  '(at the first step at or after), s (0: none; lockstep: 0)', 0.0, 10.0,
                  read_only=True),
    'dropout': _M('probability that an odometry sample is lost, seeded by noise.seed and its '
                  'stamp (0: none; lockstep: 0)', 0.0, 0.999, read_only=True),
})


@dataclass(frozen=True)
class PlantConfig:
    vessel: VesselParams
    settings: PlantSettings
    initial: InitialState
    current: Current
    lockstep: LockstepParams
    trusted: TrustedParams = TrustedParams()
    plausibility: PlausibilityParams = PlausibilityParams()
    noise: NoiseParams = NoiseParams()
    hull: HullParams = HullParams()


def build(get: Any) -> PlantConfig:
    """The checked config from the declared parameters (``get(group)``)."""
    cfg = PlantConfig(get(VESSEL), get(PLANT), get(INITIAL), get(CURRENT), get(LOCKSTEP),
                      get(TRUSTED), get(PLAUSIBILITY), get(NOISE), get(HULL))
    check_initial(cfg.vessel, cfg.initial, cfg.current, cfg.plausibility)
    check_noise_gate(cfg.noise, cfg.plausibility)
    Navigation(cfg.noise, timebase.period_ns(cfg.settings.odom_rate))  # the rate's grid rule
    if cfg.lockstep.enabled:
        check_lockstep(cfg.noise, timebase.period_ns(cfg.settings.odom_rate))
    return cfg


#: every group the plant declares, in declaration order
GROUPS = [VESSEL, PLANT, INITIAL, CURRENT, LOCKSTEP, TRUSTED, PLAUSIBILITY, NOISE, HULL]


def current_ned(cur: Current) -> tuple[float, float] | None:
    """The current in NED (north, east), m/s; None when there is none."""
    if cur.x == 0.0 and cur.y == 0.0:
        return None
    return frames.enu_to_ned_position(cur.x, cur.y)


def make_plant(cfg: PlantConfig) -> Plant:
    """The core plant at ``cfg.initial`` (ENU/FLU converted to the model's NED/FRD)."""
    s, ini = cfg.settings, cfg.initial
    x, y = frames.enu_to_ned_position(ini.x, ini.y)
    u, v, r = frames.flu_to_frd_velocity(ini.u, ini.v, ini.r)
    return Plant(VesselModel(cfg.vessel), [x, y, frames.yaw_enu_to_psi_ned(ini.yaw), u, v, r],
                 s.dt, s.integrator, current_ned(cfg.current))

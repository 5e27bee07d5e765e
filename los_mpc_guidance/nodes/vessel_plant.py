"""``vessel_plant``: the simulated Cybership II, a thin node over the core's :class:`Plant`.

The core's :class:`~los_mpc_guidance.core.plant.Plant` integrates the full 3-DOF model (1)-(2) at
``dt`` (default the paper's 0.005 s, Euler); this node publishes ``odom`` (nav_msgs/Odometry,
``odom`` -> ``base_link``, pose ENU, twist FLU, REP-103/105, core/frames.py) at ``odom_rate`` and
takes ``cmd/surge`` (T_u, N) and ``cmd/rudder`` (T_r, N m, positive turns the bow to starboard)
through the core's :class:`~los_mpc_guidance.core.plant.CommandHold` (older than ``cmd_timeout``
-> 0, NaN/inf dropped, saturated to ``vessel.max_thrust_u`` / ``max_thrust_r`` and counted;
:class:`~los_mpc_guidance.core.plant.Plant` saturates every thrust it integrates, the lockstep
``cmd/stamped`` path too). The twist is the velocity relative to the water (nu of the model).
With ``noise.*`` (:mod:`~los_mpc_guidance.core.noise`, :mod:`~los_mpc_guidance.core.navigation`)
the published odometry carries seeded measurement noise on position, heading and velocities,
at a rate of its own, late and with dropouts (the state stays exact; lockstep takes noise only); ``vessel.file`` selects the model from a
vessel file (nodes/params.py).

Time. ``publish_clock: false``: the plant follows its node clock (honours ``use_sim_time``),
integrating the elapsed time in whole ``dt`` steps. ``publish_clock: true``: the plant *is* the
clock; each step integrates ``1 / odom_rate`` simulated seconds, publishes ``/clock`` then
``odom`` stamped with the simulated time (from 0, :mod:`~los_mpc_guidance.core.timebase`):

- free-running: a steady timer ticks every ``1 / (odom_rate * real_time_factor)`` wall s;
- lockstep (``lockstep.enabled``): the next step happens when ``cmd/stamped`` for the current
  odometry stamp has arrived and, at each multiple of ``lockstep.mu_period``, that tick's
  ``guidance/mu_stamped`` (``with_planner``). A node that does not answer is named in the log and
  in ``/diagnostics``; after ``lockstep.timeout`` wall s without an answer the run stops
  (exit 1, one line: ``run cut at t = T of D s: <node> answered no step for <timeout> s ...``)
  or goes on free-running (``on_timeout``; ``lockstep left at t = ...``). Stopped by
  SIGINT/SIGTERM, the plant writes ``run end: stopped by a signal at t = T of D s``: every end
  names the simulated time reached (:mod:`los_mpc_guidance.runend`). With the recorder in ``wait_for_ready``, each planner instant
  also waits until the recorder has written the run up to one period before
  (``stack/recorded``): a slow recorder slows the run instead of losing messages (after
  ``lockstep.timeout`` the run goes on without it, and the bag audit says what is missing).

Start hold: simulated time stays at 0, and nothing is published (so that a recording holds the
whole run) until ``odom`` has ``wait_for_subscribers`` subscribers, each of ``wait_for_nodes`` subscribes
to it and each of ``wait_for_ready`` has announced ``ready`` on ``stack/ready`` (the recorder:
with every other named node's publishers matched), or ``wait_timeout`` wall s have passed: then
the run starts without the missing nodes - unless the recorder is in ``wait_for_ready`` and not
ready: a recorded run does not start without its recorder; once the barrier has made no
progress (what it waits for unchanged) for ``wait_timeout`` s the plant exits 2 with
``run refused: ...`` naming what is missing (:func:`~los_mpc_guidance.runend.barrier_verdict`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, String

from .. import contract as c
from ..core import frames, timebase
from ..core.integrators import STEPPERS
from ..core.lockstep import StepGate, barrier_missing, on_grid
from ..core.model import VesselModel, VesselParams
from ..core.navigation import Navigation, check_lockstep
from ..core.noise import NoiseParams, check_noise_gate
from ..core.plant import CommandHold, Plant
from ..core.plausibility import (PlausibilityParams, check_current, check_point, check_state,
                                 check_vessel)
from ..core.rules import TURN, finite_angle, require_bool
from ..errors import InputError, ParameterError
from ..runend import (PLANT_DONE_STATUS, barrier_verdict, cut_line, fmt_s, left_lockstep_line,
                      refused_line, signalled_line)
from .common import (ERROR, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK, PROGRESS_QOS, PUB_QOS,
                     READY_SUB_QOS, WARN, DiagnosticsWatch,
                     NodeFinished, Outputs, RunFailed, RunRefused, Seconds, Trust,
                     diagnostic_array,
                     now_seconds,
                     run_node, time_msg, wait_for_acks)
from .params import (LOCKSTEP, TRUSTED, VESSEL, Group, LockstepParams, Meta, NodeParameters,
                     TrustedParams, finite_nonneg, finite_positive)
from .params import PLAUSIBILITY
from ..hull_marker import HullParams
from .hull import HULL, HullOutput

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


def _build(get: Any) -> PlantConfig:
    cfg = PlantConfig(get(VESSEL), get(PLANT), get(INITIAL), get(CURRENT), get(LOCKSTEP),
                      get(TRUSTED), get(PLAUSIBILITY), get(NOISE), get(HULL))
    check_initial(cfg.vessel, cfg.initial, cfg.current, cfg.plausibility)
    check_noise_gate(cfg.noise, cfg.plausibility)
    Navigation(cfg.noise, timebase.period_ns(cfg.settings.odom_rate))  # the rate's grid rule
    if cfg.lockstep.enabled:
        check_lockstep(cfg.noise, timebase.period_ns(cfg.settings.odom_rate))
    return cfg


#: the recorder's node name (its ``stack/recorded`` back-pressures a lockstep run)
RECORDER = 'mcap_recorder'
#: s of wall time the plant waits at the end for its readers' acknowledgements (free-running;
#: in lockstep, at least ``lockstep.timeout``)
ACK_WAIT_S = 2.0
#: wall s between the start barrier and the first step (see ``_lockstep_watch``)
SETTLE_S = 0.3


class VesselPlant(Node):
    """Simulated vessel: commands in, odometry (and optionally /clock) out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(
            self, [VESSEL, PLANT, INITIAL, CURRENT, LOCKSTEP, TRUSTED, PLAUSIBILITY, NOISE, HULL],
            _build,
            cli_args=kwargs.get('cli_args'))
        cfg = self._params.config
        s = self._settings = cfg.settings
        self._ls = cfg.lockstep
        if self._ls.enabled and not s.publish_clock:
            raise ParameterError('lockstep.enabled needs publish_clock: true (the plant holds '
                                 'the clock while it waits)')
        ini = cfg.initial
        x, y = frames.enu_to_ned_position(ini.x, ini.y)
        u, v, r = frames.flu_to_frd_velocity(ini.u, ini.v, ini.r)
        self.plant = Plant(VesselModel(cfg.vessel), [x, y, frames.yaw_enu_to_psi_ned(ini.yaw),
                                                     u, v, r],
                           s.dt, s.integrator, self._current_of(cfg.current))
        #: the navigation: noise, rate, latency, dropouts of the published odometry (none by
        #: default: each step publishes its own state)
        self.noise = Navigation(cfg.noise, timebase.period_ns(s.odom_rate))
        self.hold = CommandHold(s.cmd_timeout, limits=(cfg.vessel.max_thrust_u,
                                                       cfg.vessel.max_thrust_r))
        #: lockstep: what the current step waits for
        self.gate = StepGate(self._ls.mu_period, self._ls.with_planner)
        self.ticks = 0
        self._generation = 0
        self._period_ns = timebase.period_ns(s.odom_rate)
        self._sim_ns = 0
        self._finished = False
        self._started = False  # free-running on /clock: odometry of t = 0 published

        self.out = Outputs(self, LOCKSTEP_PUB_QOS if self._ls.enabled else PUB_QOS)
        self.out.add(c.ODOM, Odometry)
        self.out.add(c.DIAGNOSTICS, DiagnosticArray)
        self.hull = HullOutput(self.out, cfg.hull, s.odom_rate, s.frame_id)
        tr = cfg.trusted
        # a second node of a stack node's name (trusted, awaited or this one) ends the run
        self.trust = Trust(self, stack=(_names(s.wait_for_ready) | _names(s.wait_for_nodes)
                                        | {tr.planner, tr.autopilot, tr.plant}),
                           fatal=True, started=lambda: self.ticks > 0 or self.gate.active)
        self.trust.subscribe(Float64, c.CMD_SURGE, lambda m: self._on_cmd('surge', m),
                             LATEST_QOS, tr.autopilot)
        self.trust.subscribe(Float64, c.CMD_RUDDER, lambda m: self._on_cmd('rudder', m),
                             LATEST_QOS, tr.autopilot)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = 1.0 / s.odom_rate
        self._last_diag = -math.inf
        if s.publish_clock:
            self.out.add(c.CLOCK, ClockMsg)
            self.trust.clock(tr.plant, self._ls.enabled)
            self._wait_nodes = _names(s.wait_for_nodes)
            self._wait_ready = _names(s.wait_for_ready)
            self._ready: dict[str, c.Ready] = {}
            if self._wait_ready:
                self.trust.subscribe_ready(self._on_ready, READY_SUB_QOS)
            self._waiting = (s.wait_for_subscribers > 0 or bool(self._wait_nodes)
                             or bool(self._wait_ready))
            self._wait_start = time.monotonic()
            #: what the start barrier last waited for, and since when (wall s): its progress
            self._gaps: list[str] | None = None
            self._gaps_since = self._wait_start
            self._next_hold_note = 5.0  # the hold says what it waits for every 5 s
            self._lockstep_on = self._ls.enabled
            self._settle_until: float | None = None
            #: lockstep back-pressure: what the recorder has written (s), whether a step is held
            #: for it, and whether it was given up on (lockstep.timeout)
            self._recorded = -1.0
            self._held_since: float | None = None
            self._recorder_dropped = False
            self._blamed = ''
            self._known_pubs: dict[str, list[str]] = {}
            if self._ls.enabled:
                self._cmd_sub = self.trust.subscribe(
                    Float64MultiArray, c.CMD_STAMPED, self._on_cmd_stamped, LOCKSTEP_QOS,
                    tr.autopilot)
                self._mu_sub = self.trust.subscribe(
                    Float64MultiArray, c.MU_STAMPED, self._on_mu_stamped, LOCKSTEP_QOS,
                    tr.planner)
                if RECORDER in self._wait_ready:
                    self.trust.subscribe(Float64, c.RECORDED_UP_TO, self._on_recorded,
                                         PROGRESS_QOS, RECORDER)
                self._timer = self.create_timer(0.05, self._lockstep_watch, clock=self._steady)
            else:
                self._timer = self.create_timer(period / s.real_time_factor, self._tick_clock,
                                                clock=self._steady)
        else:
            self._last_t = self._t0 = now_seconds(self)
            self._carry = 0.0
            self._timer = self.create_timer(period, self._tick_follow)
        #: a status also while nothing steps (the start barrier, a lockstep wait, a stalled
        #: node clock)
        self.diag_watch = DiagnosticsWatch(self, s.diagnostics_period, self._idle_diagnostics)
        self.get_logger().info(
            f'plant: dt={s.dt} s ({s.integrator}), odom {s.odom_rate} Hz, '
            + ('lockstep, publishing /clock' if self._ls.enabled else
               f'publishing /clock at x{s.real_time_factor}' if s.publish_clock
               else 'following the node clock'))

    @staticmethod
    def _current_of(cur: Current) -> tuple[float, float] | None:
        if cur.x == 0.0 and cur.y == 0.0:
            return None
        return frames.enu_to_ned_position(cur.x, cur.y)

    # --- time ------------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Simulated time of the state, s (the node clock unless publishing /clock)."""
        if self._settings.publish_clock:
            return timebase.ns_seconds(self._sim_ns)
        return now_seconds(self)

    def signal_note(self) -> str | None:
        """The end line after SIGINT/SIGTERM: the simulated time reached (as the plant is the
        clock; nothing when it follows another clock or had finished)."""
        if not self._settings.publish_clock or self._finished:
            return None
        return signalled_line(self.sim_time(), self._settings.duration)

    def _on_ready(self, msg: String) -> None:
        r = c.parse_ready(msg.data)
        if r is not None:
            self._ready[r.node] = r

    def _start_hold(self) -> bool:
        """True while simulated time is held at 0 (the start barrier)."""
        if not self._waiting:
            return False
        s = self._settings
        topic = self.out.publisher(c.ODOM).topic_name
        n = self.count_subscribers(topic)
        present = {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}
        missing = sorted(self._wait_nodes - present)
        not_ready = sorted(self._not_ready())
        waited = time.monotonic() - self._wait_start
        gaps = not_ready + missing + ([f'odom subscribers {n} of {s.wait_for_subscribers}']
                                      if n < s.wait_for_subscribers else [])
        now = time.monotonic()
        if gaps != self._gaps:  # progress: what the barrier waits for has changed
            self._gaps, self._gaps_since = gaps, now
        verdict = barrier_verdict(gaps, waited, s.wait_timeout,
                                  RECORDER if RECORDER in self._wait_ready else None,
                                  stalled=now - self._gaps_since)
        ready = verdict == 'start'
        if verdict == 'refuse':
            self._finished = True
            self._timer.cancel()
            raise RunRefused(refused_line(
                f'{RECORDER} not ready, and the start barrier made no progress for wait_timeout '
                f'= {fmt_s(s.wait_timeout)} s (a recorded run does not start without its '
                f'recorder; not ready: {not_ready}; missing nodes: {missing or "-"}; odom '
                f'subscribers {n} of {s.wait_for_subscribers}; waited {waited:.1f} s)'))
        if not ready and waited >= self._next_hold_note:
            self._next_hold_note += 5.0
            self.get_logger().info(
                f'start barrier: {waited:.0f} s; odom subscribers {n} of '
                f'{s.wait_for_subscribers}; missing nodes: {missing or "-"}; not ready: '
                f'{not_ready or "-"}')
        if verdict != 'wait':
            # a node of this stack's name seen now refuses the run before its first step,
            # not at the next once-a-second check after it
            self.trust.check_impostors()
            self._waiting = False
            if not ready:
                self.get_logger().warning(
                    f'starting after {waited:.1f} s with {n} of {s.wait_for_subscribers} '
                    f'odom subscribers; missing nodes: {missing}; not ready: {not_ready}: '
                    'simulated time starts')
            else:
                self.get_logger().info(
                    f'{n} odom subscribers ({", ".join(sorted(present))}); ready: '
                    f'{", ".join(sorted(self._wait_ready)) or "-"}: simulated time starts')
            return False
        return True

    def _not_ready(self) -> list[str]:
        out = barrier_missing(self._ready, self._wait_ready, self.get_name())
        if self._ls.enabled:
            odom_subs = self.out.publisher(c.ODOM).get_subscription_count()
            if odom_subs < len(self._wait_ready):
                out.append(f'odom matched by {odom_subs} of {len(self._wait_ready)} readers')
            if self._cmd_sub.get_publisher_count() == 0:
                out.append('cmd/stamped publisher')
            if self._ls.with_planner and self._mu_sub.get_publisher_count() == 0:
                out.append('guidance/mu_stamped publisher')
            # trusted.*: the trusted writer of each input pinned (writer GIDs), or every
            # writer named in the graph (without them its answers would be dropped)
            out += [(f'the trusted writer of {t} pinned' if self.trust.with_gid else
                     f'the name of a publisher of {t}') for t in self.trust.unnamed_topics()]
        return out

    def _tick_clock(self) -> None:
        """Free-running on /clock: one odometry period per timer tick."""
        if self._start_hold():
            return  # nothing is published before the barrier: a bag holds the whole run
        if not self._started:  # the first tick after the barrier: t = 0 itself
            self._started = True
            self._publish_clock_and_odom()
            return
        self._step(self.hold.thrust(self.sim_time())[0])

    def _step(self, thrust: tuple[float, float]) -> None:
        """Integrate one odometry period with ``thrust``, publish /clock and odom."""
        self._integrate(thrust)
        self._after_step()

    def _integrate(self, thrust: tuple[float, float]) -> None:
        self._maybe_reconfigure()
        self.plant.advance_steps(self._settings.steps_per_tick, thrust)
        self.ticks += 1
        self._sim_ns = self.ticks * self._period_ns

    def _after_step(self) -> None:
        self._publish_clock_and_odom()
        t = self.sim_time()
        self._maybe_diagnostics(t)
        self._maybe_finish(t)

    def _publish_clock_and_odom(self) -> None:
        t = self.sim_time()
        self.out.publish(c.CLOCK, ClockMsg(clock=time_msg(t)))
        self._publish_odom(t)

    # --- lockstep ----------------------------------------------------------------------------
    def _lockstep_watch(self) -> None:
        """Steady timer: the start barrier, then who the step waits for, and the timeout."""
        if self._finished or not self._lockstep_on:
            return
        now = time.monotonic()
        if self.ticks == 0 and not self.gate.active:  # no odometry before the barrier
            if self._start_hold():
                return  # nothing is published before the barrier: a bag holds the whole run
            if self._settle_until is None:
                # every handshake reader has matched its writer; give the writers' side of
                # those matches a moment too (a DDS match completes on both sides separately)
                self._settle_until = now + SETTLE_S
            if now < self._settle_until:
                return
            for topic in (c.CMD_STAMPED, c.MU_STAMPED):
                self._node_of(topic, '')  # remember who answers, to name them if they die
            self._begin_step()
            self._publish_clock_and_odom()
            return
        if self._held_since is not None:
            waited = now - self._held_since
            if waited > 1.0 and self._blamed != RECORDER:
                self._blamed = RECORDER
                self.get_logger().warning(
                    f'lockstep: waiting {waited:.1f} s for {RECORDER} (it has written up to '
                    f't = {self._recorded:.2f} s)')
            if waited > self._ls.timeout:
                self.get_logger().error(
                    f'lockstep: {RECORDER} is more than lockstep.timeout = {self._ls.timeout} s '
                    'behind: running on without waiting for it (the bag audit will say what is '
                    'missing)')
                self._recorder_dropped = True
                self._held_since = None
                self._publish_step()
            return
        missing = self.gate.missing()
        if not missing:
            return
        stamp = self.gate.stamp
        # at a planner instant the autopilot's commands wait for the planner's mu: with neither
        # in, the planner is named too (it may be the one that did not answer)
        also = ('' if missing != 'commands' or self.gate.mu_in else
                f'; at this planner instant it waits for {self._names_of(c.MU_STAMPED)}\'s '
                f'guidance/mu_stamped, which has not come either')
        who = (self._node_of(c.CMD_STAMPED, f'cmd/stamped for t = {stamp:.2f} s' + also)
               if missing == 'commands' else
               self._node_of(c.MU_STAMPED, f'guidance/mu_stamped for t = {stamp:.2f} s'))
        waited = self.gate.waited(now)
        if waited > 1.0 and who != self._blamed:
            self._blamed = who
            self.get_logger().warning(f'lockstep: waiting {waited:.1f} s for {who}')
            self._diagnostics(self.sim_time(), waiting=who)
        if waited > self._ls.timeout:
            topic = c.CMD_STAMPED if missing == 'commands' else c.MU_STAMPED
            why = (f'{self._names_of(topic)} answered no step for {fmt_s(self._ls.timeout)} s '
                   f'(lockstep.timeout; no {topic} for t = {stamp:.2f} s' + also
                   + ('; it has left the graph)' if 'left the graph' in who else ')'))
            self._diagnostics(self.sim_time(), waiting=who, level=ERROR)
            d = self._settings.duration
            if self._ls.on_timeout == 'stop':
                self._finished = True
                self._timer.cancel()
                raise RunFailed(cut_line(self.sim_time(), d, why))
            self.get_logger().error(
                left_lockstep_line(self.sim_time(), d, why) + ' (zero commands after '
                f'cmd_timeout = {self._settings.cmd_timeout} s)')
            self._lockstep_on = False
            self._waiting = False
            self.destroy_timer(self._timer)
            period = 1.0 / (self._settings.odom_rate * self._settings.real_time_factor)
            self._timer = self.create_timer(period, self._tick_clock, clock=self._steady)

    def _names_of(self, topic: str) -> str:
        """The node(s) that answer on ``topic`` (the last seen, if they have left the graph)."""
        self._node_of(topic, '')
        known = self._known_pubs.get(topic)
        return ', '.join(known) if known else f'the publisher of {topic} (none seen)'

    def _node_of(self, topic: str, what: str) -> str:
        """Who publishes ``topic`` (the last publishers seen, if they have left the graph)."""
        pubs = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
        names = sorted({i.node_name for i in pubs if i.node_name != self.get_name()})
        if names:
            self._known_pubs[topic] = names
            return f'{", ".join(names)} ({what})'
        known = self._known_pubs.get(topic)
        if known:
            return f'{", ".join(known)} ({what}; it has left the graph)'
        return f'a publisher of {topic} (none seen; {what})'

    def _begin_step(self) -> None:
        """Wait for the answers to the odometry of the current simulated time."""
        self._blamed = ''
        self.gate.begin(self.sim_time(), time.monotonic())

    def _on_cmd_stamped(self, msg: Float64MultiArray) -> None:
        d = msg.data
        if self._lockstep_on and len(d) >= 3 and self.gate.on_commands(
                float(d[0]), float(d[1]), float(d[2])):
            self._maybe_advance()

    def _on_mu_stamped(self, msg: Float64MultiArray) -> None:
        d = msg.data
        if self._lockstep_on and len(d) >= 2 and self.gate.on_mu(float(d[0])):
            self._maybe_advance()

    def _maybe_advance(self) -> None:
        if not self.gate.complete:
            return
        thrust = self.gate.close()
        d = self._settings.duration
        if d > 0.0 and self.sim_time() >= d - 1e-9:
            # the last step is answered too (its commands and mu are part of the run), and
            # nothing is integrated past the duration
            self._maybe_finish(self.sim_time())
            return
        self._integrate(thrust)
        if self._recorder_behind():
            self._held_since = time.monotonic()  # published once it has caught up
            return
        self._publish_step()

    def _publish_step(self) -> None:
        self._begin_step()  # before publishing: the answers to it may come at once
        self._publish_clock_and_odom()
        self._maybe_diagnostics(self.sim_time())

    def _recorder_behind(self) -> bool:
        """Lockstep with the recorder in the barrier: at each planner instant the recorder must
        have written the run up to one planner period before it (``stack/recorded``), so that a
        slow recorder slows the run instead of losing messages."""
        if RECORDER not in self._wait_ready or self._recorder_dropped:
            return False
        t = self.sim_time()
        return on_grid(t, self._ls.mu_period) and self._recorded < t - self._ls.mu_period - 1e-6

    def _on_recorded(self, msg: Float64) -> None:
        self._recorded = max(self._recorded, float(msg.data))
        if self._held_since is not None and not self._recorder_behind():
            self._held_since = None
            self._publish_step()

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
        self._maybe_reconfigure()
        self.plant.advance_steps(n, self.hold.thrust(t)[0])
        self.ticks += 1
        self._publish_odom(t)
        self._maybe_diagnostics(t)
        self._maybe_finish(t - self._t0)

    def _maybe_finish(self, elapsed: float) -> None:
        d = self._settings.duration
        if d > 0.0 and elapsed >= d - 1e-9:
            self._finished = True
            self._timer.cancel()
            self._diagnostics(self.sim_time(), done=True)  # the last status: the watch on
            # the plant (runend.PlantWatch) ends here
            # reliable delivery needs the writer alive until its readers have the last samples
            # (bounded: a killed reader never acknowledges); in lockstep as long as a step may
            # wait for its answer, since a reader kept busy (by a flood of foreign samples on
            # its topic, say) may hold the run's last samples for that long
            wait = max(ACK_WAIT_S, self._ls.timeout if self._ls.enabled else 0.0)
            if not wait_for_acks([self.out.publisher(t) for t in (c.ODOM, c.CLOCK, c.DIAGNOSTICS,
                                                                  c.HULL)
                                  if t in self.out.topics], wait):
                self.get_logger().warning(f'a reader did not acknowledge the last samples within '
                                          f'{fmt_s(wait)} s (a reader that was killed?): '
                                          f'stopping anyway')
            raise NodeFinished(f'simulated {elapsed:.3f} s (duration = {d} s): stopping')

    # --- physics ---------------------------------------------------------------------------
    def _maybe_reconfigure(self) -> None:
        if self._params.generation != self._generation:  # live change (current, cmd_timeout)
            self._generation = self._params.generation
            cfg = self._params.config
            self._settings = cfg.settings
            self.hold.timeout = cfg.settings.cmd_timeout
            self.plant.current_ned = self._current_of(cfg.current)

    def _on_cmd(self, key: str, msg: Float64) -> None:
        try:
            self.hold.put(key, msg.data, self.sim_time())
        except InputError as err:
            self.get_logger().warning(f'dropped a {err}', throttle_duration_sec=2.0)

    @property
    def cmd_dropped(self) -> int:
        return self.hold.dropped

    @property
    def cmd_timeouts(self) -> int:
        return self.hold.timeouts

    # --- output ----------------------------------------------------------------------------
    def state_ned(self) -> Any:
        """``[x, y, psi, u, v, r]`` NED/FRD (a copy)."""
        return self.plant.state.copy()

    def _publish_odom(self, t: float) -> None:
        stamp = time_msg(t)
        for stamp_ns, meas in self.noise.step(timebase.seconds_ns(t), self.plant.state):
            self._publish_fix(stamp_ns, meas, t)
        self.hull.on_odometry(self.plant.state, stamp)

    def _publish_fix(self, stamp_ns: int, meas: Any, t: float) -> None:
        f = frames.odometry_fields(meas)
        msg = Odometry()
        msg.header.stamp = time_msg(t if stamp_ns == timebase.seconds_ns(t)
                                    else timebase.ns_seconds(stamp_ns))
        msg.header.frame_id = self._settings.frame_id
        msg.child_frame_id = self._settings.child_frame_id
        msg.pose.pose.position.x, msg.pose.pose.position.y = f.x, f.y
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = f.qx, f.qy, f.qz, f.qw
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = f.u, f.v
        msg.twist.twist.angular.z = f.r
        self.out.publish(c.ODOM, msg)

    def _maybe_diagnostics(self, t: float) -> None:
        if not 0.0 <= t - self._last_diag < self._settings.diagnostics_period:
            self._diagnostics(t)  # (a clock jump back: a status at once)

    def _idle_diagnostics(self) -> None:
        """The steady fallback: a status with what holds the plant, if anything."""
        if self._finished:
            return
        waiting = ''
        if self._settings.publish_clock and self._waiting:
            waiting = 'the start barrier (simulated time held at 0)'
        elif self._settings.publish_clock and self._lockstep_on and self.gate.active:
            waiting = self.gate.missing() or ''
        self._diagnostics(self.sim_time(), waiting=waiting)

    def _diagnostics(self, t: float, waiting: str = '',
                     level: int | None = None, done: bool = False) -> None:
        self._last_diag = t
        self.diag_watch.sent()
        stale = self.hold.stale() if not (self._settings.publish_clock and self._lockstep_on) \
            else []
        lvl = WARN if (stale and self.ticks > 0) or waiting else OK
        if level is not None:
            lvl = level
        foreign = self.trust.problems()
        if foreign:
            lvl = ERROR
        if waiting:
            msg = f'lockstep: waiting for {waiting}'
        elif stale:
            msg = 'no fresh command on ' + ', '.join(f'cmd/{k}' for k in stale) + ' (using 0)'
        else:
            msg = 'running'
        if done:
            msg = f'{PLANT_DONE_STATUS}: simulated {fmt_s(t)} s'
        if foreign:
            msg = '; '.join(foreign + [msg])
        values: list[tuple[str, object]] = [
            ('sim_time', Seconds(t)), ('ticks', self.ticks), ('cmd_timeouts', self.hold.timeouts),
            ('cmd_dropped', self.hold.dropped + self.gate.dropped),
            ('cmd_saturated', self.hold.saturated), ('thrust_saturated', self.plant.saturated),
            ('thrust_surge', self.hold.value('surge')),
            ('thrust_rudder', self.hold.value('rudder')), ('waiting_for', waiting or '-')]
        values += self.trust.values()
        values += self.out.counters()
        self.out.publish(c.DIAGNOSTICS, diagnostic_array(self, t, lvl, msg, values))

    def _thrust_value(self, key: str) -> float:
        return self.hold.value(key)


def _names(text: str) -> set[str]:
    return {n.strip() for n in text.split(',') if n.strip()}


def main(args: list[str] | None = None) -> int:
    return run_node(VesselPlant, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())

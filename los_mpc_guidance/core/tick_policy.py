"""The planner node's tick policy, ROS-free: what ``mpc_planner`` does at each input and tick.

:class:`TickPolicy` holds the planner's inputs (the newest good odometry, the autopilot's
``guidance/state`` decoded by :func:`decode_state`) and decides, for each input and each tick of
the node's timer, what the node does; the node only moves messages and clocks:

- **Free-running** (a timer every T_s on the node clock): :meth:`TickPolicy.free_tick` builds the
  tick's :class:`~.planner.PlanRequest` (or the ``fallback_zero`` of a missing or stale input);
  a node clock that went back (the ``/clock`` source restarted) forgets the odometry, Delta and
  the plausibility gate's history first; a previous solve still running answers the tick with
  mu = 0 (``solver busy``). An input may ask for a tick at once (:class:`FreeTick`): the first
  odometry and Delta (``tick_on_first_state``) or a new leg (a switch), outside the grid.
- **Lockstep**: :meth:`TickPolicy.lockstep_step` answers each step whose odometry and
  ``guidance/state`` carry the same stamp, once per stamp, if the stamp is a planner instant
  (:func:`~.lockstep.on_grid`, a whole multiple of T_s) or a leg switch; the solve runs to the
  end (no deadline: the plant waits). A step whose odometry was refused (implausible, wrong
  frame) is still answered, with mu = 0, so that the handshake goes on (the run then differs
  from its twin, which the twin check reports).

Every decision is a :class:`TickDecision`: publish its result at once, or solve its request.
:meth:`TickPolicy.published` keeps the counters of what left, :func:`tick_level` and
:meth:`TickPolicy.tick_values` are the tick's diagnostics, :func:`tick_record` its
``guidance/tick`` record (:mod:`los_mpc_guidance.contract`).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import contract as c
from ..errors import InputError, ParameterError
from .controller import GuidanceSnapshot
from .frames import NedState
from .guidance import GuidanceParams, StraightPath
from .lockstep import on_grid
from .model import VesselModel
from .mpc import LosMpc, MpcParams, MpcResult, MpcStatus
from .planner import AnytimeMpc, Planner, PlanRequest, zero_result
from .plausibility import OdometryGate
from .rules import require_bool
from .stability import StabilityParams

#: the MPC backends the planner node may run (:mod:`.mpc_backend`); the first is the default
PLANNER_BACKENDS = ('buffered', 'reference')


def _finite(name: str, v: float, positive: bool) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0.0 if positive
                                                                  else v >= 0.0)):
        raise ParameterError(f'{name} = {v!r} must be a finite number '
                             + ('> 0' if positive else '>= 0'))


@dataclass(frozen=True)
class PlannerSettings:
    """The planner node's own settings (s)."""

    deadline: float = 0.5
    odom_timeout: float = 1.0
    delta_timeout: float = 1.0
    odom_max_age: float = 1.0
    odom_max_future: float = 0.5
    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    tick_on_first_state: bool = True
    mpc_backend: str = PLANNER_BACKENDS[0]

    def __post_init__(self) -> None:
        require_bool('tick_on_first_state', self.tick_on_first_state)
        for name in ('deadline', 'odom_timeout', 'delta_timeout', 'odom_max_age',
                     'odom_max_future'):
            _finite(name, getattr(self, name), True)
        if self.mpc_backend not in PLANNER_BACKENDS:
            raise ParameterError(f'mpc_backend = {self.mpc_backend!r} must be one of '
                                 f'{list(PLANNER_BACKENDS)}')


@dataclass(frozen=True)
class TestSettings:
    """Test-only knobs."""

    solve_delay_s: float = 0.0

    def __post_init__(self) -> None:
        _finite('test.solve_delay_s', self.solve_delay_s, False)


def planner_mpc(model: VesselModel, guidance: GuidanceParams, stability: StabilityParams,
                params: MpcParams, backend: str = PLANNER_BACKENDS[0],
                compile_in_background: bool = False) -> LosMpc:
    """The planner's :class:`~.mpc.LosMpc` on ``backend`` (:data:`PLANNER_BACKENDS`), as the
    node builds it (``compile_in_background``: the buffered backend evaluates on CasADi's
    virtual machine, the same numbers, until its native code is compiled) and as its twin
    does (``tools/twin.py``)."""
    if backend not in PLANNER_BACKENDS:
        raise ParameterError(f'mpc_backend = {backend!r} must be one of {list(PLANNER_BACKENDS)}')
    if backend == 'buffered' and compile_in_background:
        from functools import partial
        from .mpc_backend import BufferedBackend
        return LosMpc(model, guidance, stability, params,
                      backend=partial(BufferedBackend, compile_in_background=True))
    return LosMpc(model, guidance, stability, params, backend=backend)


def decode_state(d: object) -> tuple[GuidanceSnapshot, StraightPath | None] | None:
    """``guidance/state`` (:data:`~los_mpc_guidance.contract.LAYOUTS`) as a snapshot and the
    active leg's line (None for a 4-element record: the planner's own ``path.*`` line).

    Returns None for a record too short or with a non-finite stamp, Delta or mu (ignored);
    raises :class:`~los_mpc_guidance.errors.InputError` for a full record whose leg fields
    are not a leg index, a 0/1 flag and a line within the plausible bounds (counted as dropped).
    """
    d = list(d)  # type: ignore[call-overload]
    if len(d) < 4 or not all(math.isfinite(v) for v in d[:3]):
        return None
    n = len(c.LAYOUTS[c.GUIDANCE_STATE])
    if len(d) < n:
        return GuidanceSnapshot(float(d[0]), float(d[1]), float(d[2]), float(d[3])), None
    leg, switched, y_int, x0, y0, course = (float(v) for v in d[4:n])
    if not (all(math.isfinite(v) for v in d[4:n]) and leg >= 0.0 and leg == int(leg)
            and abs(x0) <= 1e150 and abs(y0) <= 1e150 and abs(course) <= 1e3):
        raise InputError(f'guidance/state {d[4:n]}: leg, switched, y_int and the leg line must '
                         'be finite, leg a whole number >= 0, the line within 1e150 m')
    return (GuidanceSnapshot(float(d[0]), float(d[1]), float(d[2]), float(d[3]), int(leg),
                             switched != 0.0, y_int), StraightPath(x0, y0, course))


@dataclass
class SolveJob:
    """One free-running tick's solve, handed to a worker thread: the request, the solver it
    runs on, when the tick began (``time.monotonic()``, s), the test-only delay per SQP
    iteration (s) and an event set when the solve has returned."""

    req: PlanRequest
    anytime: AnytimeMpc
    t_wall: float
    delay_s: float
    done: threading.Event = field(default_factory=threading.Event)


@dataclass(frozen=True)
class FreeTick:
    """An input asks the free-running node for a tick now (``switch``: for a new leg, outside
    the T_s grid: the grid's next tick stays where it was)."""

    switch: bool = False


@dataclass(frozen=True)
class TickDecision:
    """One tick's answer: publish ``result`` at once, or (``result`` None) solve ``request``.

    ``request`` None: no request was built (an input missing or refused): no bounds to publish.
    ``delta``: Delta at the tick (m), for a predicted Delta when the result has none.
    ``count``: whether a ``fallback_zero`` result still counts as a fallback when it leaves
    (False: already counted). ``log``: a line for the node's log (``level`` 'warning' or
    'error'); ``clock_jumped``: the node clock went back before this tick (inputs forgotten).
    """

    stamp: float
    request: PlanRequest | None
    result: MpcResult | None
    delta: float
    count: bool = True
    log: str = ''
    level: str = 'warning'
    clock_jumped: bool = False


@dataclass
class TickPolicy:
    """The planner node's decisions (module docstring), over its core :class:`Planner`.

    ``path``: the planner's own ``path.*`` line (NED), for a 4-element ``guidance/state``.
    ``before_tick``: called when a lockstep step is answered with a solve, before its request
    is built (the node applies a live parameter change there).
    """

    planner: Planner
    path: StraightPath
    guidance: GuidanceParams
    sample_time: float  # s
    horizon: int
    lockstep: bool = False
    tick_on_first_state: bool = True
    gate: OdometryGate | None = None
    before_tick: Callable[[], None] = lambda: None
    odom: tuple[NedState, float] | None = None
    snap: GuidanceSnapshot | None = None
    #: the active leg's line of the newest guidance/state (None: a 4-element record)
    leg_path: StraightPath | None = None
    #: lockstep: (stamp s, why) of the last odometry dropped; steps answered without one
    refused: tuple[float, str] | None = None
    last_tick_time: float = -math.inf
    last_lockstep_stamp: float = -math.inf
    state_dropped: int = 0
    switch_ticks: int = 0
    deadline_misses: int = 0
    fallbacks: int = 0
    busy_ticks: int = 0
    odom_dropped: int = 0
    refused_steps: int = 0
    last_status: str = ''
    #: per request tick: (leg line, along-track at the tick, y_int) for the predicted path
    geom: dict[int, tuple[StraightPath, float, float]] = field(default_factory=dict)

    @property
    def ticks(self) -> int:
        return self.planner.ticks

    def replan(self, planner: Planner) -> None:
        """A new planner (a live parameter change); the tick count goes on."""
        planner.ticks = self.planner.ticks
        self.planner = planner

    # --- inputs ------------------------------------------------------------------------------
    def on_odom(self, odom: tuple[NedState, float]) -> FreeTick | TickDecision | None:
        """A good odometry ``(state, stamp s)``."""
        self.odom = odom
        return self._after_input()

    def on_odom_dropped(self, stamp: float, why: str) -> TickDecision | None:
        """An odometry stamped ``stamp`` was dropped (``why``); in lockstep its step is still
        answered."""
        self.odom_dropped += 1
        if not self.lockstep:
            return None
        self.refused = (stamp, why)
        return self.lockstep_step()

    def on_state(self, data: object) -> FreeTick | TickDecision | None:
        """A ``guidance/state`` record (:func:`decode_state`)."""
        try:
            dec = decode_state(data)
        except InputError:
            self.state_dropped += 1
            return None
        if dec is None:
            return None
        snap, line = dec
        new_leg = snap.switched or (line != self.leg_path and self.snap is not None)
        self.snap, self.leg_path = snap, line
        return self._after_input(new_leg)

    def _after_input(self, new_leg: bool = False) -> FreeTick | TickDecision | None:
        if self.lockstep:
            return self.lockstep_step()
        if (self.ticks == 0 and self.tick_on_first_state and self.odom is not None
                and self.snap is not None):
            return FreeTick(False)
        if new_leg and self.ticks > 0 and self.odom is not None:
            self.switch_ticks += 1
            return FreeTick(True)  # mu for the new leg now, not at the next sample
        return None

    # --- ticks -------------------------------------------------------------------------------
    def request(self, now: float, odom: tuple[NedState, float] | None,
                snap: GuidanceSnapshot | None) -> PlanRequest | MpcResult:
        """The core's request on the leg the autopilot reported; keeps the leg geometry of the
        tick for its predicted path (:meth:`take_geometry`)."""
        line = self.leg_path
        req = self.planner.request(now, odom, snap, leg_path=line)
        if isinstance(req, PlanRequest) and odom is not None and snap is not None:
            path = line if line is not None else self.path
            along = path.errors(odom[0].x, odom[0].y)[0]
            y_int = snap.y_int if self.guidance.mode == 'ilos' else 0.0
            self.geom[req.tick] = (path, along, y_int)
            while len(self.geom) > 8:
                self.geom.pop(next(iter(self.geom)))
        return req

    def take_geometry(self, req: PlanRequest | None) -> tuple[StraightPath, float, float] | None:
        return self.geom.pop(req.tick, None) if req is not None else None

    def free_tick(self, now: float, switch: bool,
                  running: Callable[[], PlanRequest | None]) -> TickDecision:
        """The free-running tick at node time ``now`` (s); ``running()``: the request of a solve
        still under way, if any."""
        jumped = now < self.last_tick_time
        if jumped:  # a new time base (the /clock source restarted)
            self.odom = self.snap = None
            if self.gate is not None:
                self.gate.forget()
        if not switch:
            self.last_tick_time = now
        req = self.request(now, self.odom, self.snap)
        if isinstance(req, MpcResult):
            self.fallbacks += 1
            return TickDecision(now, None, req, float(req.predicted_delta[0]),
                                log=f'{req.message}: publishing mu = 0', clock_jumped=jumped)
        prev = running()
        if prev is not None:
            self.busy_ticks += 1
            self.fallbacks += 1
            self.deadline_misses += 1
            return TickDecision(
                now, req, zero_result(req.state.delta, self.horizon, 'solver busy'),
                req.state.delta, count=False, clock_jumped=jumped,
                log=f'tick {req.tick}: the previous solve (tick {prev.tick}) is still running: '
                    'mu = 0')
        return TickDecision(now, req, None, req.state.delta, clock_jumped=jumped)

    def _answers(self, t: float, snap: GuidanceSnapshot) -> bool:
        """Lockstep: whether the step ``t`` is one this planner answers, once: a planner
        instant (a whole multiple of T_s) or a leg switch."""
        return ((on_grid(t, self.sample_time) or snap.switched)
                and not c.same_stamp(t, self.last_lockstep_stamp))

    def lockstep_step(self) -> TickDecision | None:
        """Lockstep: the answer to the step the inputs now complete, if it is one to answer."""
        odom, snap, refused = self.odom, self.snap, self.refused
        if refused is not None and snap is not None and c.same_stamp(refused[0], snap.stamp):
            t, why = refused
            if not self._answers(t, snap):
                return None
            self.last_lockstep_stamp = t
            self.refused_steps += 1
            self.fallbacks += 1
            msg = f'lockstep: the odometry of t = {t:.2f} s was dropped ({why}): mu = 0 for it'
            return TickDecision(t, None, zero_result(snap.delta, self.horizon, msg), snap.delta,
                                log=msg, level='error')
        if odom is None or snap is None or not c.same_stamp(odom[1], snap.stamp):
            return None
        t = odom[1]
        if not self._answers(t, snap):
            return None
        if not on_grid(t, self.sample_time):
            self.switch_ticks += 1
        self.last_lockstep_stamp = t
        self.before_tick()
        req = self.request(t, odom, snap)
        if isinstance(req, MpcResult):
            self.fallbacks += 1
            return TickDecision(t, None, req, snap.delta)
        return TickDecision(t, req, None, req.state.delta)

    def on_deadline(self, res: MpcResult | None) -> None:
        """The deadline cut a solve (``res``: what it published, None: the solve had returned)."""
        if res is not None:
            self.deadline_misses += 1

    def on_solved(self, res: MpcResult | None) -> None:
        """A free-running solve returned (None: the deadline had taken the tick)."""
        if res is not None and res.deadline_hit:
            self.deadline_misses += 1

    # --- what leaves ---------------------------------------------------------------------------
    def published(self, req: PlanRequest | None, res: MpcResult, count: bool = True) -> int:
        """A tick's result leaves: count it; returns the tick's number (the counter may have
        moved on: the next tick's request is built while a solve is published)."""
        if res.status is MpcStatus.FALLBACK_ZERO and count and req is not None:
            self.fallbacks += 1
        self.last_status = res.status.value
        return req.tick if req is not None else self.ticks

    def leg_of(self, req: PlanRequest | None) -> int:
        """The leg a tick's mu is for."""
        if req is not None:
            return req.leg
        return self.snap.leg if self.snap is not None else 0

    def tick_values(self, tick: int, req: PlanRequest | None, res: MpcResult,
                    delays_ms: tuple[float, float], deadline_s: float, rejected: int,
                    solver_errors: int, tick_time: object) -> list[tuple[str, object]]:
        """The tick's diagnostic values (``delays_ms``: publish delay in wall and node ms;
        ``tick_time``: the tick's stamp as the node formats it)."""
        gate = self.gate
        return [
            ('status', res.status.value), ('mu', float(res.mu)),
            ('solve_time_ms', res.solve_time_s * 1e3), ('iterations', res.iterations),
            ('deadline_misses', self.deadline_misses), ('fallbacks', self.fallbacks),
            ('ticks', tick), ('publish_delay_ms', delays_ms[0]),
            ('publish_delay_node_ms', delays_ms[1]), ('deadline_ms', deadline_s * 1e3),
            ('busy_ticks', self.busy_ticks), ('no_state_ticks', self.planner.no_state_ticks),
            ('odom_dropped', self.odom_dropped),
            ('odom_implausible', gate.dropped if gate is not None else 0),
            ('refused_steps', self.refused_steps), ('leg', self.leg_of(req)),
            ('switch_ticks', self.switch_ticks), ('state_dropped', self.state_dropped),
            ('rejected_mu', rejected), ('solver_errors', solver_errors),
            ('tick_time', tick_time), ('message', res.message)]

    def idle_text(self) -> str:
        """Why no tick came for a while: the input still missing, or the wait for a sample."""
        missing = [n for n, v in (('odometry', self.odom), ('guidance/state', self.snap))
                   if v is None]
        if missing:
            return 'no tick: waiting for ' + ', '.join(missing)
        return 'no tick: waiting for the next sample' + (' (lockstep)' if self.lockstep else '')

    def idle_values(self) -> tuple[str, list[tuple[str, object]]]:
        """The idle status's text and values (not a tick's: ``idle`` says why)."""
        text = self.idle_text()
        return text, [('idle', text), ('ticks', self.ticks), ('fallbacks', self.fallbacks),
                      ('deadline_misses', self.deadline_misses),
                      ('odom_dropped', self.odom_dropped),
                      ('odom_implausible', self.gate.dropped if self.gate is not None else 0)]


def tick_level(res: MpcResult, foreign: bool) -> str:
    """The tick's diagnostic level: ``'error'`` (a rejected mu, a solver error, a foreign
    writer), ``'ok'`` (optimal, or best feasible without a deadline) or ``'warn'`` (deadline
    hit, solver busy, no state, no feasible iterate)."""
    if res.rejected or res.error or foreign:
        return 'error'
    if res.status is MpcStatus.OPTIMAL or (res.status is MpcStatus.BEST_FEASIBLE
                                           and not res.deadline_hit):
        return 'ok'
    return 'warn'


def tick_record(stamp: float, res: MpcResult, low: float, high: float) -> tuple[float, ...]:
    """The ``guidance/tick`` record of a tick (:data:`~los_mpc_guidance.contract.LAYOUTS`):
    stamp (s), status code (:data:`~los_mpc_guidance.contract.TICK_STATUS`), solve time (s),
    SQP iterations (-1: cut by the deadline), mu (m/s) and its interval [low, high] (m/s; 0, 0
    when no request was built), 1.0 if the deadline was hit."""
    return (float(stamp), float(c.tick_status_code(res.status.value)), float(res.solve_time_s),
            float(res.iterations), float(res.mu), float(low), float(high),
            1.0 if res.deadline_hit else 0.0)


def predicted_delta(res: MpcResult, horizon: int, delta: float) -> list[float]:
    """``guidance/predicted_delta``: Delta[0..H] of the result (m), or ``delta`` held when the
    result has none that is finite."""
    pred = np.asarray(res.predicted_delta, dtype=float)
    if not np.all(np.isfinite(pred)):
        pred = np.full(horizon + 1, delta)
    return [float(x) for x in pred]


def predicted_path_points(res: MpcResult, geom: tuple[StraightPath, float, float] | None,
                          guidance: GuidanceParams, sample_time: float
                          ) -> list[tuple[float, float]] | None:
    """The predicted trajectory in NED (m): y_k of the MPC's prediction (13)-(18) at
    along-track ``along_0 + k u_d T_s`` on the tick's leg (ILOS: y_k = e_k - sigma y_int, the
    integral held over the horizon as in the prediction); None when the tick has no
    prediction (a fallback, a deadline cut) or no geometry (``geom``: the tick's leg line,
    along-track at the tick (m) and y_int, :meth:`TickPolicy.take_geometry`)."""
    y = np.asarray(res.predicted_y, dtype=float)
    if geom is None or y.size == 0 or not np.all(np.isfinite(y)):
        return None
    path, along0, y_int = geom
    step = guidance.u_d * sample_time
    off = guidance.ilos_gain * y_int if guidance.mode == 'ilos' else 0.0
    return [path.point(along0 + k * step, float(yk) - off) for k, yk in enumerate(y)]

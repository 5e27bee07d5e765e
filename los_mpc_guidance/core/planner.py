"""The planner's per-tick logic and the anytime MPC, ROS-free (paper eqs. 11-12, 18-23).

:class:`Planner` turns one tick's inputs (the newest odometry, the autopilot's
:class:`~.controller.GuidanceSnapshot`) into a :class:`PlanRequest` - the MPC state and the
admissible interval of (11)-(12) at the tick - or, when an input is missing or stale, a
``fallback_zero`` result. :class:`AnytimeMpc` owns everything about one solve that may end
early: the stop condition (the deadline), the incumbent (best feasible iterate so far), the
fallback to mu = 0 (always admissible while Delta is in [Delta1, Delta2]), the final
:meth:`~.stability.StabilitySet.check_mu` of every mu that leaves, and recovery from a solver
that raises (reset, fallback, the next tick solves again). It always returns an
:class:`~.mpc.MpcResult`.

On a route (:mod:`.route`) the planner solves for the leg the autopilot follows: the
snapshot's ``leg`` (the guidance controller owns the switching rule, so the two cannot
disagree), and its ``switched`` flag asks for a tick at once (the headless loop solves at the
switch instant, outside the T_s grid). The request carries the leg, so that the mu can be
tagged with it (:meth:`~.controller.GuidanceController.on_mu` drops a mu for another leg).

In ILOS mode (``guidance.mode: ilos``, ``guidance`` given) the MPC keeps the paper's
prediction model (13)-(18) but predicts from the error the heading law acts on,
``e = y + sigma y_int`` (:func:`~.guidance.los_error`, with the snapshot's integral state), in
place of y: the integral state is held over the horizon and the current is not modelled.
Theorem 1's set is evaluated at e too (the request's bounds, the final check), as the
controller's per-step clamp is. Measured (README, "Currents (ILOS)"): predicting from the
measured y instead (current and integral as pure mismatch) sees the crab angle as a heading
towards the path, drives Delta to Delta2 and leaves |y| at 0.57-0.61 m after 400 s in a
0.05 m/s cross current; predicting from e brings |y| below 0.003 m, no constraint violated.

The deadline is one mechanism: whoever owns the clock (the planner node's deadline timer, or a
budget in a headless run) calls :meth:`AnytimeMpc.cut`, which returns the incumbent (or zero)
at once and makes the solve under way stop at its next iteration.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .controller import GuidanceSnapshot
from .frames import NedState
from .guidance import GuidanceParams, StraightPath, los_error
from .mpc import LosMpc, MpcResult, MpcState, MpcStatus
from .route import Route
from .stability import MuInterval, StabilitySet


@dataclass(frozen=True)
class PlanRequest:
    """One tick's solve: when, from what, and the interval every mu is checked against."""

    tick: int
    stamp: float  # s, the tick's time (node clock)
    state: MpcState
    bounds: MuInterval
    sample_time: float  # s, T_s: a mu is held this long
    leg: int = 0  # the route leg the state is measured on (0 on a single path)


@dataclass(frozen=True)
class PlannerTimeouts:
    """How old the inputs may be at a tick (s)."""

    odom_timeout: float = 1.0
    state_timeout: float = 1.0


def zero_result(state_delta: float, horizon: int, message: str, solve_time_s: float = 0.0,
                iterations: int = 0, deadline_hit: bool = False) -> MpcResult:
    """The ``fallback_zero`` result: mu = 0, Delta predicted constant."""
    return MpcResult(mu=0.0, status=MpcStatus.FALLBACK_ZERO, cost=None, iterations=iterations,
                     solve_time_s=solve_time_s, mu_sequence=np.zeros(horizon),
                     predicted_delta=np.full(horizon + 1, state_delta),
                     predicted_y=np.full(horizon + 1, np.nan), deadline_hit=deadline_hit,
                     message=message)


class Planner:
    """Builds each tick's :class:`PlanRequest` (paper: MPC at T_s, from the measured state).

    ``path``: the straight path, or a :class:`~.route.Route` whose leg is the snapshot's.
    ``guidance``: the autopilot's guidance parameters, for its mode (None: LOS; in ILOS mode
    the MPC solves from ``e = y + sigma y_int``, module docstring).
    """

    def __init__(self, stability: StabilitySet, path: StraightPath | Route, sample_time: float,
                 horizon: int, timeouts: PlannerTimeouts = PlannerTimeouts(),
                 guidance: GuidanceParams | None = None) -> None:
        self.stability = stability
        self.path = path
        self.guidance = guidance
        self.sample_time = sample_time
        self.horizon = horizon
        self.timeouts = timeouts
        self.ticks = 0
        self.no_state_ticks = 0

    def request(self, now: float, odom: tuple[NedState, float] | None,
                snapshot: GuidanceSnapshot | None,
                leg_path: StraightPath | None = None) -> PlanRequest | MpcResult:
        """The tick at ``now`` (s): a request, or a ``fallback_zero`` result saying which input
        is missing or older than its timeout.

        ``leg_path``: the active leg's line as the guidance controller reports it (the
        ``mpc_planner`` node reads it from ``guidance/state``, so that it follows the route the
        autopilot follows, however that route was given); it replaces ``self.path`` for this
        tick and the request carries ``snapshot.leg``."""
        self.ticks += 1
        to = self.timeouts
        why = ''
        if odom is None or now - odom[1] > to.odom_timeout:
            why = 'no fresh odometry'
        elif snapshot is None or now - snapshot.stamp > to.state_timeout:
            why = 'no fresh guidance state (Delta)'
        elif not self.stability.delta_in_bounds(snapshot.delta, 1e-9):
            why = f'Delta = {snapshot.delta} outside [Delta1, Delta2]'
        elif leg_path is None and isinstance(self.path, Route) and \
                not 0 <= snapshot.leg < self.path.n_legs:
            why = f'leg {snapshot.leg} is not a leg of the route ({self.path.n_legs} legs)'
        if why:
            self.no_state_ticks += 1
            delta = snapshot.delta if snapshot is not None else math.nan
            return zero_result(delta, self.horizon, why)
        assert odom is not None and snapshot is not None
        st = odom[0]
        if leg_path is not None:
            path = leg_path
        else:
            path = self.path.legs[snapshot.leg] if isinstance(self.path, Route) else self.path
        _, y = path.errors(st.x, st.y)
        if self.guidance is not None:
            y = los_error(y, snapshot.y_int, self.guidance)  # e = y + sigma y_int in ILOS mode
        state = MpcState(cross_track=y, psi_rel=path.relative_heading(st.psi), u=st.u,
                         v=st.v, r=st.r, delta=snapshot.delta, mu_prev=snapshot.mu_prev)
        bounds = self.stability.admissible_mu(y, snapshot.delta, self.sample_time)
        on_route = leg_path is not None or isinstance(self.path, Route)
        return PlanRequest(self.ticks, now, state, bounds, self.sample_time,
                           snapshot.leg if on_route else 0)


class AnytimeMpc:
    """One :class:`LosMpc` behind an anytime interface (see the module docstring).

    Thread use: :meth:`solve` on one worker thread, :meth:`cut` from another (the deadline);
    whichever comes first for a request owns its result (:meth:`solve` returns None for a
    request that was cut). A caller that hands requests to a worker calls :meth:`begin` at the
    hand-over, so that a deadline that comes before the worker has started the solve still
    owns the tick (the solve then returns None at once, without iterating).
    """

    def __init__(self, mpc: LosMpc) -> None:
        self.mpc = mpc
        self._lock = threading.Lock()
        self._current: PlanRequest | None = None
        self._cut = False
        self._started = False
        #: solves that raised (the solver was reset each time)
        self.solver_errors = 0
        #: mu that failed the final check (replaced by 0; never expected)
        self.rejected = 0

    @property
    def horizon(self) -> int:
        return self.mpc.params.horizon

    def solve(self, req: PlanRequest, budget_s: float | None = None,
              clock: Callable[[], float] = time.perf_counter,
              iteration_hook: Callable[[int], None] | None = None) -> MpcResult | None:
        """Solve ``req``; None if :meth:`cut` took it first. Never raises for a solver failure:
        an exception ends the tick with ``fallback_zero`` (message names it) and resets the
        solver, so the next tick solves from scratch."""
        with self._lock:
            if self._current is req and self._cut:  # the deadline came before the solve began
                self._current = None
                return None
            if self._current is not req:
                self._current, self._cut, self._started = req, False, False

        def hook(k: int) -> None:
            self._started = True
            if iteration_hook is not None:
                iteration_hook(k)
        t0 = clock()
        try:
            res = self.mpc.solve(req.state, budget_s=budget_s, clock=clock, iteration_hook=hook,
                                 should_stop=lambda: self._cut)
        except (ArithmeticError, RuntimeError, ValueError, TypeError, IndexError) as err:
            # qpOASES/OSQP/CasADi raise RuntimeError; NaN propagation ValueError; a result
            # that is data, not a crash (issue: "a solver that cannot die")
            self.solver_errors += 1
            self.mpc.reset()
            res = replace(zero_result(
                req.state.delta, self.horizon,
                f'solver raised {type(err).__name__}: {err}; solver reset, mu = 0',
                solve_time_s=clock() - t0), error=f'{type(err).__name__}: {err}')
        with self._lock:
            self._current = None
            if self._cut:
                return None
        return self._checked(req, res)

    def begin(self, req: PlanRequest) -> None:
        """``req`` is handed over for a solve (on another thread): from now on :meth:`cut`
        owns it if it comes first, even before :meth:`solve` has started."""
        with self._lock:
            self._current, self._cut, self._started = req, False, False

    def cut(self, req: PlanRequest, elapsed_s: float) -> MpcResult | None:
        """The deadline for ``req``: its best feasible iterate so far, or zero (None if the
        solve already returned). The solve under way stops at its next iteration."""
        with self._lock:
            if self._current is not req or self._cut:
                return None
            self._cut = True  # _current stays req until solve() has seen the cut
            started = self._started
        inc = self.mpc.incumbent if started else None
        n = self.horizon
        if inc is not None and math.isfinite(inc[1]):
            mu = inc[0]
            res = MpcResult(mu=mu, status=MpcStatus.BEST_FEASIBLE, cost=inc[1], iterations=-1,
                            solve_time_s=elapsed_s, mu_sequence=np.full(n, mu),
                            predicted_delta=req.state.delta + req.sample_time * mu
                            * np.arange(n + 1, dtype=float),
                            predicted_y=np.full(n + 1, np.nan), deadline_hit=True,
                            message='deadline: best feasible iterate so far')
        else:
            res = zero_result(req.state.delta, n, 'deadline: no feasible iterate yet',
                              solve_time_s=elapsed_s, iterations=-1, deadline_hit=True)
        return self._checked(req, res)

    def _checked(self, req: PlanRequest, res: MpcResult) -> MpcResult:
        """The final gate: a mu that fails :meth:`StabilitySet.check_mu` at the tick's state is
        replaced by 0 (status ``fallback_zero``, message says so)."""
        s = req.state
        if self.mpc.stability.check_mu(s.cross_track, s.delta, res.mu, req.sample_time):
            return res
        self.rejected += 1
        return replace(zero_result(s.delta, self.horizon,
                                   f'mu = {res.mu} failed check_mu at the tick state: mu = 0',
                                   solve_time_s=res.solve_time_s, iterations=res.iterations,
                                   deadline_hit=res.deadline_hit), rejected=True)

"""Anytime MPC of the lookahead rate mu = Delta_dot, paper eqs. (18)-(23).

Discrete problem (23) over ``w = [mu_0, ..., mu_{H-1}]`` (piecewise constant, period T_s)::

    min  sum_{j=0}^{H-1} (y_dot[j] + K_y y[j])^2 + K_Delta Delta[j]^2 + K_mu mu[j]^2      (23)
    s.t. s[j+1] = Fbar(s[j], mu[j]),  Delta[j+1] = Delta[j] + T_s mu[j]                     (22)
         Delta1 <= Delta[j] <= Delta2                  (11, j = 1..H; linear in w)
         alpha lambda1(y[j], Delta[j]) <= mu[j] <= alpha lambda2(y[j], Delta[j])   (12, j = 0..H-1)
         |mu[j]| <= Delta_bar                          (12)

``Fbar`` integrates the cascade closed loop (``closed_loop.py``) over one sample with a fixed-step
integrator (the paper: Euler, 0.005 s; the default here: RK4, 0.2 s), and applies the xi_r jump
at each switch of mu. The cost is a sum of squares, so the solver is a Gauss-Newton SQP:
CasADi builds the residuals, constraints and their Jacobians once (SX, expanded); each
iteration solves a convex QP with OSQP (set up once, updated in place, warm-started) and takes
a step accepted by an l1 merit function.

Anytime: :meth:`LosMpc.solve` returns within its wall-clock budget (checked between iterations)
a :class:`MpcResult`. The status is ``optimal`` (converged), ``best_feasible`` (the lowest-cost
iterate that satisfied every constraint) or ``fallback_zero`` (mu = 0, always admissible while
Delta is in [Delta1, Delta2]). Before a mu leaves, it passes
:meth:`StabilitySet.check_mu`, float code independent of the solver; a candidate that fails is
replaced by 0, so an infeasible mu is never returned.
"""

from __future__ import annotations

import enum
import math
import threading
import time
import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Iterator

import casadi as ca
import numpy as np

from ..errors import ParameterError, SolverError
from .closed_loop import (ClosedLoopConstants, cascade_rhs, cascade_state, cross_track_rate,
                          exp_rk4_step, xi_r_jump)
from .guidance import GuidanceParams
from .integrators import STEPPERS
from .mpc_backend import (BACKENDS, Evaluation, MpcBackend, MpcProblem, OsqpQp, QpoasesQp,
                          quiet_stdout)
from .model import VesselModel
from .stability import StabilityParams, StabilitySet, lambda_roots

FloatArray = np.ndarray

#: prediction integrators: the paper's Euler, RK4 on the whole cascade, or exponential RK4
#: (exact xi and Delta, RK4 on y and v; the default)
INTEGRATORS = ('euler', 'rk4', 'exp_rk4')


class MpcStatus(str, enum.Enum):
    """Outcome of one solve."""

    OPTIMAL = 'optimal'
    BEST_FEASIBLE = 'best_feasible'
    FALLBACK_ZERO = 'fallback_zero'


@dataclass(frozen=True)
class MpcParams:
    """MPC settings. Defaults: the paper's T_s, H_p and weights; exponential RK4 with 0.5-s steps.

    :meth:`paper` gives the paper's own discretisation (Euler, 0.005 s).
    """

    sample_time: float = 1.0  # T_s, s
    horizon: int = 13  # H_p, samples
    k_y: float = 0.06  # 1/s
    k_delta: float = 5e-7  # 1/s^2
    k_mu: float = 1e-5
    integrator: str = 'exp_rk4'  # 'euler' | 'rk4' | 'exp_rk4'
    substep: float = 0.5  # s, integration step inside a sample
    max_iter: int = 30  # SQP iterations
    step_tol: float = 1e-6  # m/s: converged when the full step is this small, or when the
    cost_tol: float = 1e-6  # QP predicts a relative decrease below this and mu_0 moves < step_tol
    accept_tol: float = 1e-4  # m/s: an accepted step this small ends the solve (no new Jacobian)
    constraint_margin: float = 1e-7  # m/s: the solver's (12) is this much tighter than the check
    qp_solver: str = 'qpoases'  # 'qpoases' (casadi's dense active set) | 'osqp'
    cse: bool = False  # CasADi common-subexpression elimination: faster Jacobians, slow build

    def __post_init__(self) -> None:
        def bad(name: str, rule: str) -> ParameterError:
            return ParameterError(f'mpc.{name} = {getattr(self, name)!r} must be {rule}')

        for name in ('sample_time', 'substep', 'k_y', 'k_delta', 'k_mu', 'step_tol', 'cost_tol',
                     'accept_tol'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise bad(name, 'a finite number > 0')
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise bad('horizon', 'an integer >= 1')
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise bad('max_iter', 'an integer >= 1')
        if self.integrator not in INTEGRATORS:
            raise bad('integrator', f'one of {list(INTEGRATORS)}')
        n = self.sample_time / self.substep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ParameterError(
                f'mpc.substep = {self.substep} must divide mpc.sample_time = {self.sample_time} '
                'into a whole number of steps')
        if not isinstance(self.cse, bool):
            raise bad('cse', 'true or false')
        if self.qp_solver not in ('qpoases', 'osqp'):
            raise bad('qp_solver', "'qpoases' or 'osqp'")
        if not (math.isfinite(self.constraint_margin) and 0.0 <= self.constraint_margin < 1e-3):
            raise bad('constraint_margin', 'in [0, 1e-3)')

    @property
    def substeps(self) -> int:
        return int(round(self.sample_time / self.substep))

    @staticmethod
    def paper(**changes: object) -> 'MpcParams':
        """The paper's discretisation: Euler with 0.005-s steps inside each 1-s sample."""
        args: dict[str, object] = {'integrator': 'euler', 'substep': 0.005}
        args.update(changes)
        return MpcParams(**args)  # type: ignore[arg-type]


@dataclass(frozen=True)
class MpcState:
    """What a solve starts from: the measured state in the path frame, Delta and the mu in force.

    ``cross_track`` y (m), ``psi_rel`` = psi - chi_p (rad), ``u, v, r`` (m/s, m/s, rad/s, FRD),
    ``delta`` (m), ``mu_prev`` (m/s, the mu applied until now).
    """

    cross_track: float
    psi_rel: float
    u: float
    v: float
    r: float
    delta: float
    mu_prev: float = 0.0

    def finite(self) -> bool:
        return all(math.isfinite(x) for x in (self.cross_track, self.psi_rel, self.u, self.v,
                                              self.r, self.delta, self.mu_prev))


@dataclass(frozen=True)
class MpcResult:
    """One solve's outcome. A failed solve is data: the status says what mu is."""

    mu: float
    status: MpcStatus
    cost: float | None  # value of (23) for mu_sequence, None for the zero fallback
    iterations: int
    solve_time_s: float
    mu_sequence: FloatArray = field(repr=False)
    predicted_delta: FloatArray = field(repr=False)  # Delta[0..H]
    predicted_y: FloatArray = field(repr=False)  # y[0..H]
    max_violation: float = 0.0  # of the returned sequence, in the solver's own constraints
    deadline_hit: bool = False
    message: str = ''
    rejected: bool = False  # the mu failed the final check_mu and was replaced by 0
    error: str = ''  # the solver raised this (the tick fell back to 0)


#: the names these had here before the backends had a module of their own
_Eval = Evaluation
_QpoasesBackend = QpoasesQp
_OsqpBackend = OsqpQp
_quiet_stdout = quiet_stdout


class LosMpc:
    """The MPC of the paper, built once for a model, guidance, stability set and settings.

    Call :meth:`solve` once per sample; it warm-starts from the shifted previous solution.
    Not re-entrant: one solve at a time (the planner node runs it on one worker thread).

    ``backend``: how the problem is evaluated and its QPs solved (:mod:`.mpc_backend`):
    ``'reference'`` (keyword calls returning ``DM``; the oracle) or ``'buffered'`` (native code
    through numpy buffers; the same iterates, a fraction of the time per solve), or a callable
    that builds a backend from the :class:`~.mpc_backend.MpcProblem` (e.g.
    ``functools.partial(BufferedBackend, compile_in_background=True)``).
    """

    def __init__(self, model: VesselModel, guidance: GuidanceParams,
                 stability: StabilityParams, params: MpcParams | None = None,
                 backend: str | Callable[[MpcProblem], MpcBackend] = 'reference') -> None:
        if isinstance(backend, str):
            if backend not in BACKENDS:
                raise ParameterError(f'MPC backend = {backend!r} must be one of '
                                     f'{list(BACKENDS)}')
            backend = BACKENDS[backend]
        self.params = params if params is not None else MpcParams()
        self.guidance = guidance
        self.stability = StabilitySet(model, guidance.u_d, stability)
        self.constants = ClosedLoopConstants.from_model(model, guidance)
        self._lock = threading.Lock()
        self._incumbent: tuple[float, float] | None = None
        self._w_prev: FloatArray | None = None
        try:
            self._build_functions()
            self._build_qp()
            self.backend: MpcBackend = backend(self.problem)
        except (RuntimeError, ValueError) as err:  # casadi and osqp raise these
            raise SolverError(f'could not build the MPC: {err}') from err

    # --- construction ------------------------------------------------------------------------
    def _build_functions(self) -> None:
        p, c, st = self.params, self.constants, self.stability
        n_h = p.horizon
        w = ca.SX.sym('w', n_h)
        s0 = ca.SX.sym('s0', 6)
        mu_prev = ca.SX.sym('mu_prev')
        alpha = st.params.alpha
        sq_kd, sq_km = math.sqrt(p.k_delta), math.sqrt(p.k_mu)

        s = s0
        mu_old = mu_prev
        res, cons, deltas, ys = [], [], [s0[5]], [s0[0]]
        for j in range(n_h):
            mu = w[j]
            s = ca.vertcat(s[0], s[1], s[2], s[3], s[4] + xi_r_jump(s[0], s[5], mu_old, mu), s[5])
            y_dot = cross_track_rate(ca.vertsplit(s), c, ca)
            res += [y_dot + p.k_y * s[0], sq_kd * s[5], sq_km * mu]
            lam1, lam2 = lambda_roots(s[0], s[5], st.x_d, st.y_d, st.u_d, ca.sqrt, ca.if_else)
            cons += [mu - alpha * lam1 - p.constraint_margin,
                     alpha * lam2 - mu - p.constraint_margin]

            def f(x: ca.SX, mu: ca.SX = mu) -> ca.SX:
                return ca.vertcat(*cascade_rhs(ca.vertsplit(x), mu, c, ca))

            for _ in range(p.substeps):
                if p.integrator == 'exp_rk4':
                    s = ca.vertcat(*exp_rk4_step(ca.vertsplit(s), mu, p.substep, c, ca))
                else:
                    s = STEPPERS[p.integrator](f, s, p.substep)
            # Delta is integrated exactly (22b), whatever the integrator
            s = ca.vertcat(s[0], s[1], s[2], s[3], s[4], deltas[-1] + p.sample_time * mu)
            deltas.append(s[5])
            ys.append(s[0])
            mu_old = mu
        r_vec = ca.vertcat(*res)
        g_vec = ca.vertcat(*cons)
        par = ca.vertcat(s0, mu_prev)
        values = [r_vec, g_vec, ca.vertcat(*deltas), ca.vertcat(*ys)]
        # values alone (line-search trials) and values with Jacobians (accepted iterates)
        opts = {'cse': True} if p.cse else {}
        self._f_val = ca.Function('mpc_val', [w, par], values, opts)
        self._f_jac = ca.Function('mpc_jac', [w, par],
                                  values + [ca.jacobian(r_vec, w), ca.jacobian(g_vec, w)], opts)

    def _build_qp(self) -> None:
        p, st = self.params, self.stability.params
        n = p.horizon
        self._lower_sum = np.tril(np.ones((n, n))) * p.sample_time  # Delta[j+1] - Delta[0]
        self._a_lin = np.vstack([np.tril(np.ones((n, n))), np.eye(n)])
        self._delta_lo = st.delta1 + p.constraint_margin
        self._delta_hi = st.delta2 - p.constraint_margin
        self._mu_max = st.delta_bar - p.constraint_margin
        self.problem = MpcProblem(self._f_val, self._f_jac, n, p.sample_time, self._lower_sum,
                                  self._a_lin, self._delta_lo, self._delta_hi, self._mu_max,
                                  p.qp_solver)

    # --- evaluation (the backend's) ----------------------------------------------------------
    def _evaluate(self, w: FloatArray, par: FloatArray, jacobians: bool) -> Evaluation:
        return self.backend.evaluate(w, par, jacobians)

    def _with_jacobians(self, e: Evaluation, par: FloatArray) -> Evaluation:
        return e if e.jr is not None else self.backend.evaluate(e.w, par, True)

    def _qp_step(self, e: Evaluation, delta0: float) -> tuple[FloatArray, FloatArray] | None:
        """The Gauss-Newton QP of one SQP iteration, in the step d:
        ``min 1/2 d'J'J d + (J'r)'d`` s.t. ``g + J_g d >= 0`` and (11), |mu| <= Delta_bar on
        ``w + d``. Returns ``(d, multipliers of the nonlinear rows)`` or None if it failed."""
        return self.backend.qp_step(e, delta0)

    # --- the anytime solve -------------------------------------------------------------------
    @property
    def incumbent(self) -> tuple[float, float] | None:
        """``(mu, cost)`` of the best feasible iterate of the solve under way (or of the last one),
        already through the independent check; safe to read from another thread."""
        return self._incumbent

    def reset(self) -> None:
        """Forget the warm start (e.g. after a jump in the state), and whatever the backend
        carries from solve to solve (the buffered backend: the QP's hot start)."""
        self._w_prev = None
        self.backend.reset()

    def cascade_of(self, state: MpcState) -> list[float]:
        return cascade_state(state.cross_track, state.psi_rel, state.u, state.v, state.r,
                             state.delta, state.mu_prev, self.guidance.u_d)

    def solve(self, state: MpcState, budget_s: float | None = None,
              clock: Callable[[], float] = time.perf_counter,
              iteration_hook: Callable[[int], None] | None = None,
              should_stop: Callable[[], bool] | None = None) -> MpcResult:
        """Solve (23) from ``state``; stop iterating once ``budget_s`` seconds of ``clock`` have
        passed or ``should_stop()`` is true (both checked between iterations; neither: no limit,
        deterministic). ``iteration_hook(k)`` runs before iteration k."""
        t0 = clock()
        p = self.params
        n = p.horizon
        st = self.stability
        self._incumbent = None
        if not state.finite() or not st.delta_in_bounds(state.delta, 0.0):
            return self._zero_result(state, t0, clock, 0, 'state not finite or Delta outside '
                                     '[Delta1, Delta2]; mu = 0')
        # The solver's (11) is tighter by constraint_margin, so a Delta exactly on Delta1 (where
        # the autopilot's per-step clamp leaves it) would make even mu = 0 infeasible for it:
        # predict from Delta moved at most that margin inside; every candidate is still checked
        # against the true state.
        solver_state = dataclasses.replace(
            state, delta=min(max(state.delta, self._delta_lo), self._delta_hi))
        par = np.array(self.cascade_of(solver_state) + [state.mu_prev])
        w0 = np.zeros(n)
        if self._w_prev is not None:
            w0 = np.clip(np.concatenate([self._w_prev[1:], self._w_prev[-1:]]),
                         -self._mu_max, self._mu_max)
        best: Evaluation | None = None

        def consider(e: Evaluation) -> None:
            nonlocal best
            if e.violation <= 0.5 * p.constraint_margin and (best is None or e.cost < best.cost):
                if st.check_mu(state.cross_track, state.delta, float(e.w[0]), p.sample_time):
                    best = e
                    self._incumbent = (float(e.w[0]), e.cost)

        def out_of_time() -> bool:
            return ((budget_s is not None and clock() - t0 >= budget_s)
                    or (should_stop is not None and should_stop()))

        e = self._evaluate(w0, par, True)
        consider(e)
        if best is None and np.any(w0 != 0.0):  # infeasible warm start: start from mu = 0
            e = self._evaluate(np.zeros(n), par, True)
            consider(e)
        nu = 1.0  # l1 penalty of the merit function
        converged = False
        deadline_hit = False
        it = 0
        while it < p.max_iter:
            if out_of_time():
                deadline_hit = True
                break
            if iteration_hook is not None:
                iteration_hook(it)
                if out_of_time():
                    deadline_hit = True
                    break
            it += 1
            e = self._with_jacobians(e, par)
            step = self._qp_step(e, state.delta)
            if step is None:
                break
            d, duals = step
            predicted = -float(grad_dot(e, d))
            if (e.violation <= 0.5 * p.constraint_margin and abs(float(d[0])) <= p.step_tol
                    and predicted <= p.cost_tol * e.cost):
                converged = True  # the QP predicts no worthwhile decrease and mu_0 is settled
                break
            nu = max(nu, 2.0 * float(np.max(np.abs(duals), initial=0.0)) + 1e-6)
            merit0 = e.cost + nu * e.violation
            d_max = float(np.max(np.abs(d)))
            t = 1.0
            accepted = None
            slope = 2.0 * float(e.r @ (e.jr @ d))  # exact d(cost)/dt at t = 0 along d
            while t * d_max > p.step_tol:
                trial = self._evaluate(e.w + t * d, par, False)
                if trial.cost + nu * trial.violation < merit0:
                    accepted = trial
                    # Gauss-Newton ignores the residuals' curvature, so full steps can
                    # overshoot (iterates that alternate about the optimum): go to the
                    # minimum of the quadratic through cost(0), slope(0) and cost(t)
                    curv = trial.cost - e.cost - slope * t
                    if curv > 0.0:
                        t_star = -slope * t * t / (2.0 * curv)
                        if 0.05 * t < t_star < 0.95 * t:
                            better = self._evaluate(e.w + t_star * d, par, False)
                            if better.cost + nu * better.violation < \
                                    trial.cost + nu * trial.violation:
                                accepted, t = better, t_star
                    break
                t *= 0.5
            if accepted is None:  # no descent along a step longer than step_tol: stationary
                converged = e.violation <= 0.5 * p.constraint_margin
                break
            e = accepted
            consider(e)
            if t * d_max <= p.accept_tol:
                converged = e.violation <= 0.5 * p.constraint_margin
                break

        if best is None:
            return self._zero_result(state, t0, clock, it, 'no feasible iterate'
                                     + (' before the deadline' if deadline_hit else ''),
                                     deadline_hit)
        self._w_prev = best.w.copy()
        status = (MpcStatus.OPTIMAL if converged and np.array_equal(best.w, e.w)
                  else MpcStatus.BEST_FEASIBLE)
        if deadline_hit:
            msg = f'deadline after {it} iterations: best feasible iterate'
        elif status is MpcStatus.OPTIMAL:
            msg = f'converged in {it} iterations'
        else:
            msg = f'stopped after {it} iterations: best feasible iterate'
        return MpcResult(mu=float(best.w[0]), status=status, cost=best.cost, iterations=it,
                         solve_time_s=clock() - t0, mu_sequence=best.w.copy(),
                         predicted_delta=best.delta, predicted_y=best.y,
                         max_violation=best.violation, deadline_hit=deadline_hit, message=msg)

    def _zero_result(self, state: MpcState, t0: float, clock: Callable[[], float], it: int,
                     message: str, deadline_hit: bool = False) -> MpcResult:
        n = self.params.horizon
        self._incumbent = (0.0, math.inf)
        return MpcResult(mu=0.0, status=MpcStatus.FALLBACK_ZERO, cost=None, iterations=it,
                         solve_time_s=clock() - t0, mu_sequence=np.zeros(n),
                         predicted_delta=np.full(n + 1, state.delta),
                         predicted_y=np.full(n + 1, np.nan), deadline_hit=deadline_hit,
                         message=message)


def grad_dot(e: Evaluation, d: FloatArray) -> float:
    """Gauss-Newton model of the cost change along d: ``2 r'J d + d'J'J d`` (negative = descent)."""
    jd = e.jr @ d
    return float(2.0 * e.r @ jd + jd @ jd)

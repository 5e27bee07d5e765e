"""How :class:`~.mpc.LosMpc` evaluates its problem and solves its QPs: the MPC's backends.

:class:`~.mpc.LosMpc` builds problem (23) once - the residuals, the constraints (11)-(12) and
their Jacobians as CasADi SX functions, the linear rows of (11) and (12) - and runs the
Gauss-Newton SQP. A backend (chosen at construction, ``LosMpc(..., backend=...)``) does the two
numeric chores of each iteration on that :class:`MpcProblem`:

- :meth:`evaluate`: the residuals, constraints, predicted Delta and y (and the Jacobians) at one
  iterate, with its cost and worst constraint violation;
- :meth:`qp_step`: the Gauss-Newton QP of one iteration.

Backends (:data:`BACKENDS`):

- ``'reference'`` (:class:`ReferenceBackend`): keyword calls of the CasADi functions returning
  ``DM``, QPs through CasADi's qpOASES (or OSQP). The oracle.
- ``'buffered'`` (:class:`BufferedBackend`): the same functions rebuilt dense, compiled to
  native code (:func:`~.native.native`) and called through numpy buffers, and the same qpOASES
  QPs written into the solver's buffers: the same numbers in, the same operations, so the same
  iterates (a test checks bit-identity on the solves of a run); most of a reference solve's time
  is the conversions, not the arithmetic. Each :meth:`reset` makes a new qpOASES solver
  (qpOASES hot-starts each call from the previous one in the same memory; a fresh solver makes
  a run independent of the runs before it). With ``qp_solver = 'osqp'`` the evaluations are
  buffered and the QPs go through OSQP as in the reference. ``compile_in_background``: a
  function not yet in the native-code cache is evaluated in CasADi's virtual machine (the same
  numbers) while it compiles on a thread, then through the native code (the planner node, so
  that a first start or a live change of an MPC setting does not wait for the compiler).
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import threading
from dataclasses import dataclass
from typing import Callable, Iterator, Protocol

import casadi as ca
import numpy as np

FloatArray = np.ndarray


@dataclass
class Evaluation:
    """Problem (23) at one iterate ``w`` (m/s): residuals ``r``, constraint rows ``g`` of (12)
    (>= 0 when met), predicted Delta[0..H] (m) and y[0..H] (m), the Jacobians (None for a
    line-search trial), ``cost = r'r`` and the worst violation of (11)-(12) (m, m/s)."""

    w: FloatArray
    r: FloatArray
    g: FloatArray
    delta: FloatArray
    y: FloatArray
    jr: FloatArray | None
    jg: FloatArray | None
    cost: float
    violation: float


@dataclass(frozen=True)
class MpcProblem:
    """What a backend works on: the CasADi functions of (23) and the QP's constant data.

    ``f_val(w, par)`` -> (r, g, Delta, y); ``f_jac`` adds dr/dw and dg/dw. ``lower_sum``:
    Delta[j+1] - Delta[0] = lower_sum @ w; ``a_lin``: the linear rows of (11) and (12);
    ``delta_lo, delta_hi`` (m) and ``mu_max`` (m/s): (11) and (12) tightened by the margin.
    """

    f_val: ca.Function
    f_jac: ca.Function
    horizon: int
    sample_time: float  # s
    lower_sum: FloatArray
    a_lin: FloatArray
    delta_lo: float
    delta_hi: float
    mu_max: float
    qp_solver: str  # 'qpoases' | 'osqp'

    def violation(self, w: FloatArray, g: FloatArray, delta: FloatArray) -> float:
        """The worst violation of (12)'s rows ``g``, (11) on Delta[1..H] and |mu| <= Delta_bar."""
        d1 = delta[1:]
        return max(0.0, -float(g.min()), float(d1.max()) - self.delta_hi,
                   self.delta_lo - float(d1.min()), float(abs(w).max()) - self.mu_max)

    def qp_bounds(self, e: Evaluation, delta0: float) -> tuple[FloatArray, FloatArray]:
        """The QP's row bounds in the step d: ``g + J_g d >= 0``, (11) and |mu| <= Delta_bar
        on ``w + d`` (``delta0``: Delta at the tick, m)."""
        n = self.horizon
        cum = self.lower_sum @ e.w
        ts = self.sample_time
        lo = np.concatenate([-e.g, (self.delta_lo - delta0 - cum) / ts, -self.mu_max - e.w])
        hi = np.concatenate([np.full(2 * n, np.inf), (self.delta_hi - delta0 - cum) / ts,
                             self.mu_max - e.w])
        return lo, hi


class MpcBackend(Protocol):
    """A backend of :class:`~.mpc.LosMpc` (module docstring)."""

    name: str

    def evaluate(self, w: FloatArray, par: FloatArray, jacobians: bool) -> Evaluation: ...

    def qp_step(self, e: Evaluation, delta0: float) -> tuple[FloatArray, FloatArray] | None:
        """``min 1/2 d'J'J d + (J'r)'d`` over the step d under :meth:`MpcProblem.qp_bounds`:
        ``(d, multipliers of the nonlinear rows)``, or None if the QP failed."""
        ...

    def reset(self) -> None: ...


class ReferenceBackend:
    """Keyword calls returning ``DM``; QPs through :class:`QpoasesQp` or :class:`OsqpQp`."""

    name = 'reference'

    def __init__(self, problem: MpcProblem) -> None:
        self.problem = problem
        n = problem.horizon
        self._qp = {'qpoases': QpoasesQp, 'osqp': OsqpQp}[problem.qp_solver](n, 4 * n)

    def evaluate(self, w: FloatArray, par: FloatArray, jacobians: bool) -> Evaluation:
        pb = self.problem
        out = (pb.f_jac if jacobians else pb.f_val)(w, par)
        r = np.asarray(out[0]).ravel()
        g = np.asarray(out[1]).ravel()
        delta = np.asarray(out[2]).ravel()
        viol = max(0.0, float(-g.min()),
                   float(np.max(delta[1:] - pb.delta_hi)), float(np.max(pb.delta_lo - delta[1:])),
                   float(np.max(np.abs(w)) - pb.mu_max))
        return Evaluation(w=w, r=r, g=g, delta=delta, y=np.asarray(out[3]).ravel(),
                          jr=np.asarray(out[4]) if jacobians else None,
                          jg=np.asarray(out[5]) if jacobians else None,
                          cost=float(r @ r), violation=viol)

    def qp_step(self, e: Evaluation, delta0: float) -> tuple[FloatArray, FloatArray] | None:
        pb = self.problem
        n = pb.horizon
        assert e.jr is not None and e.jg is not None
        hess = e.jr.T @ e.jr + 1e-12 * np.eye(n)
        grad = e.jr.T @ e.r
        lo, hi = pb.qp_bounds(e, delta0)
        return self._qp.solve(hess, grad, np.vstack([e.jg, pb.a_lin]), lo, hi, 2 * n)

    def reset(self) -> None:
        """Nothing beyond the solver's warm start (:meth:`LosMpc.reset`): the QP solver keeps
        its hot start."""


class BufferedBackend:
    """The functions as native code through numpy buffers, qpOASES through its buffers."""

    name = 'buffered'

    def __init__(self, problem: MpcProblem, compile_in_background: bool = False) -> None:
        from .native import Buffered, dense, native, native_in_background
        self.problem = problem
        f_val, f_jac = dense(problem.f_val), dense(problem.f_jac)
        self._val_vm, self._jac_vm = f_val, f_jac
        self._val = Buffered(native(f_val, cached_only=compile_in_background))
        self._jac = Buffered(native(f_jac, cached_only=compile_in_background))
        #: compilations still running (:meth:`wait_native`)
        self.compiling: list[threading.Thread] = []
        if compile_in_background:
            # the virtual machine until the native code is loaded: the same numbers (a test
            # checks it), so a solve's iterates do not depend on when the swap happens
            for f, attr in ((f_val, '_val'), (f_jac, '_jac')):
                if getattr(self, attr).f is f:
                    self.compiling.append(native_in_background(
                        f, lambda g, attr=attr: setattr(self, attr, Buffered(g))))
        n = problem.horizon
        self._reg = 1e-12 * np.eye(n)
        self._n_r = problem.f_val.nnz_out(0)
        self._n_g = problem.f_val.nnz_out(1)
        self._buffered_cls = Buffered
        self._osqp = OsqpQp(n, 4 * n) if problem.qp_solver == 'osqp' else None
        if self._osqp is None:
            self._new_qp()

    @property
    def native(self) -> bool:
        """Both functions run as native code (not the virtual machine)."""
        return self._val.f is not self._val_vm and self._jac.f is not self._jac_vm

    def wait_native(self, timeout_s: float | None = None) -> bool:
        """Wait for the background compilations; True if both functions are native now."""
        for t in self.compiling:
            t.join(timeout_s)
        return self.native

    def _new_qp(self) -> None:
        """A new qpOASES solver (module docstring): about a millisecond."""
        n = self.problem.horizon
        qp = QpoasesQp(n, 4 * n)  # quiet: it prints its banner when created
        solver = qp.solver
        with quiet_stdout():  # and the banner again for the buffer's memory
            self._qpb = self._buffered_cls(solver)
        self._qp_in = dict(zip(solver.name_in(), self._qpb.args))
        self._qp_out = dict(zip(solver.name_out(), self._qpb.res))
        self._qp_in['lbx'][:] = -np.inf
        self._qp_in['ubx'][:] = np.inf
        # A = [J_g; a_lin] column-major: view (n, m) whose row j is column j of A
        self._a_cols = self._qp_in['a'].reshape(n, 4 * n)
        self._a_cols[:, 2 * n:] = self.problem.a_lin.T
        self._h_mat = self._qp_in['h'].reshape(n, n)
        self._qp_fresh = True

    def reset(self) -> None:
        """A new qpOASES solver: no hot start from the solves before."""
        if self._osqp is None:
            self._new_qp()

    def evaluate(self, w: FloatArray, par: FloatArray, jacobians: bool) -> Evaluation:
        b = self._jac if jacobians else self._val
        b.args[0][:] = w
        b.args[1][:] = par
        b()
        out = b.res
        r, g, delta, y = out[0].copy(), out[1].copy(), out[2].copy(), out[3].copy()
        n = self.problem.horizon
        jr = jg = None
        if jacobians:
            jr = out[4].reshape(n, self._n_r).T.copy()
            jg = out[5].reshape(n, self._n_g).T.copy()
        return Evaluation(w=w, r=r, g=g, delta=delta, y=y, jr=jr, jg=jg, cost=float(r @ r),
                          violation=self.problem.violation(w, g, delta))

    def qp_step(self, e: Evaluation, delta0: float) -> tuple[FloatArray, FloatArray] | None:
        """The reference's QP (same matrices and bounds), written into the qpOASES buffers."""
        pb = self.problem
        n = pb.horizon
        assert e.jr is not None and e.jg is not None
        if self._osqp is not None:
            lo, hi = pb.qp_bounds(e, delta0)
            return self._osqp.solve(e.jr.T @ e.jr + self._reg, e.jr.T @ e.r,
                                    np.vstack([e.jg, pb.a_lin]), lo, hi, 2 * n)
        q = self._qp_in
        self._h_mat[:] = (e.jr.T @ e.jr + self._reg).T  # column-major, as DM(h) stores it
        q['g'][:] = e.jr.T @ e.r
        cum = pb.lower_sum @ e.w
        ts = pb.sample_time
        self._a_cols[:, :2 * n] = e.jg.T
        lba, uba = q['lba'], q['uba']
        lba[:2 * n] = -e.g
        lba[2 * n:3 * n] = (pb.delta_lo - delta0 - cum) / ts
        lba[3 * n:] = -pb.mu_max - e.w
        uba[:2 * n] = 1e20  # np.minimum(inf, 1e20), as the reference passes it
        uba[2 * n:3 * n] = np.minimum((pb.delta_hi - delta0 - cum) / ts, 1e20)
        uba[3 * n:] = np.minimum(pb.mu_max - e.w, 1e20)
        if self._qp_fresh:  # and may print when a memory is first used
            with quiet_stdout():
                self._qpb()
            self._qp_fresh = False
        else:
            self._qpb()
        if not self._qpb.buf.stats().get('success', False):
            return None
        return self._qp_out['x'].copy(), self._qp_out['lam_a'][:2 * n].copy()


#: the backends by name (``LosMpc(..., backend=name)``)
BACKENDS: dict[str, Callable[[MpcProblem], MpcBackend]] = {
    'reference': ReferenceBackend, 'buffered': BufferedBackend}


class QpoasesQp:
    """Dense QPs through CasADi's qpOASES interface (active set: exact, fast for 13 variables)."""

    def __init__(self, n: int, m: int) -> None:
        with quiet_stdout():  # qpOASES prints its licence banner when it is created
            self.solver = ca.conic('mpc_qp', 'qpoases',
                                   {'h': ca.Sparsity.dense(n, n), 'a': ca.Sparsity.dense(m, n)},
                                   {'printLevel': 'none', 'error_on_fail': False})

    def solve(self, h: FloatArray, g: FloatArray, a: FloatArray, lo: FloatArray, hi: FloatArray,
              n_dual: int) -> tuple[FloatArray, FloatArray] | None:
        out = self.solver(h=h, g=g, a=a, lba=lo, uba=np.minimum(hi, 1e20))
        if not self.solver.stats().get('success', False):
            return None
        return np.asarray(out['x']).ravel(), np.asarray(out['lam_a']).ravel()[:n_dual]


class OsqpQp:
    """The same QPs through OSQP (set up once with a dense pattern, updated in place, warm
    started). Kept as the alternative; on these ill-conditioned Gauss-Newton QPs it is slower
    and less accurate than qpOASES (see the README's benchmark)."""

    def __init__(self, n: int, m: int) -> None:
        # imported here: the nodes' start-up does not pay for OSQP and scipy.sparse (about
        # 0.3 s of CPU in each process) unless a solver of this kind is built
        import osqp
        import scipy.sparse as sp
        self._ok = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        self._p_rows, self._p_cols = _csc_pattern(np.triu(np.ones((n, n))))
        self._a_rows, self._a_cols = _csc_pattern(np.ones((m, n)))
        p_mat = sp.csc_matrix((np.ones(len(self._p_rows)), (self._p_rows, self._p_cols)),
                              shape=(n, n))
        a_mat = sp.csc_matrix((np.ones(len(self._a_rows)), (self._a_rows, self._a_cols)),
                              shape=(m, n))
        self._qp = osqp.OSQP()
        self._qp.setup(p_mat, np.zeros(n), a_mat, -np.ones(m), np.ones(m), verbose=False,
                       polishing=True, eps_abs=1e-9, eps_rel=1e-9, max_iter=4000,
                       warm_starting=True)

    def solve(self, h: FloatArray, g: FloatArray, a: FloatArray, lo: FloatArray, hi: FloatArray,
              n_dual: int) -> tuple[FloatArray, FloatArray] | None:
        self._qp.update(Px=h[self._p_rows, self._p_cols], Ax=a[self._a_rows, self._a_cols],
                        q=g, l=lo, u=hi)
        res = self._qp.solve()
        if res.info.status_val not in self._ok:
            return None
        return np.asarray(res.x), np.asarray(res.y)[:n_dual]


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence file descriptor 1 (C libraries print there) for the duration of the block."""
    sys.stdout.flush()
    libc = ctypes.CDLL(None)
    libc.fflush(None)
    saved = os.dup(1)
    try:
        with open(os.devnull, 'w') as devnull:
            os.dup2(devnull.fileno(), 1)
        with contextlib.redirect_stdout(io.StringIO()):  # CasADi prints through sys.stdout
            yield
    finally:
        libc.fflush(None)  # C stdio buffers what it printed: drop it into /dev/null first
        os.dup2(saved, 1)
        os.close(saved)


def _csc_pattern(mask: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Row and column indices of the nonzeros of ``mask`` in CSC (column-major) order."""
    cols, rows = np.nonzero(mask.T)
    return rows, cols

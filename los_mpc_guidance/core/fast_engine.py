"""The compiled headless engine: ``simulate(cfg, engine='compiled')`` (issue 12).

The reference loop (:mod:`.simulation`) composes the core objects the nodes wrap and calls them
once per control instant from Python. This engine runs the same closed loop with the Python
loop taken out:

- **Between two MPC samples** the autopilot's steps - Delta advanced by ``dt mu`` (22b) and kept
  in [Delta1, Delta2] (11), mu clamped to the admissible interval of (11)-(12) for one control
  period, the LOS reference (6), the autopilot (4)-(5), the actuator saturation - and the plant's
  integration of (1)-(2) are one CasADi ``Function`` (:class:`SampleStepper`, one control step
  as an SX function, ``mapaccum`` over the steps of a sample), built once per structure and
  evaluated through numpy buffers. Every coefficient (the two vessel models, gains, Theorem 1's
  constants, the path, the current) is an input, so one build serves every scenario with the
  same step sizes. The arithmetic is written out in the order of the Python code it mirrors
  (:meth:`.guidance.Autopilot.compute`, :meth:`.stability.StabilitySet._roots`,
  :meth:`.model.VesselModel.nu_dot`, :func:`.model.plant_rhs`), so it agrees with the reference
  to rounding (CasADi's ``hypot``, ``fmod`` and ``atan2`` against ``math``'s).
- **The MPC** is :class:`BufferedLosMpc`: the same :class:`~.mpc.LosMpc` (same SX residuals,
  constraints and Jacobians, same Gauss-Newton SQP, same qpOASES QPs), called through CasADi
  function buffers instead of keyword calls returning ``DM`` (most of a solve's time was the
  conversions, not the arithmetic). Every mu still leaves through :class:`~.planner.AnytimeMpc`
  and :meth:`~.stability.StabilitySet.check_mu`, as in the reference. Each run starts from a
  new qpOASES solver, so runs do not depend on the runs before them.
- **Native code**: those functions (the sample's steps, the MPC's values and Jacobians) are
  compiled to C once per machine (:func:`native`: CasADi's code generator and ``cc``, cached
  on disk under :func:`native_cache_dir`); the same operations, so the same numbers as
  CasADi's virtual machine, which is used when no compiler is found or ``LOS_MPC_NATIVE=0``.

Not supported (a ``ValueError`` names the option): ``wire_frames`` (the ENU/FLU round trip of
the stack's twin), a ``mu_timeout`` shorter than the MPC's sample time (mu would go stale
inside a sample), ``mpc.qp_solver = 'osqp'``, an ``mpc`` that is not a
:class:`BufferedLosMpc`, a ``route`` and ``guidance.mode = 'ilos'`` (issue 11: the reference
engine runs them). A state the control law cannot represent (non-finite commands: the
reference then zeroes the commands and counts it) raises
:class:`~los_mpc_guidance.errors.InputError` here. The plausibility gate on odometry is a flag
of each compiled step (its rules with a 0.1 % margin); where one is down, the reference's
:class:`~.plausibility.OdometryGate` replays the sample and raises the reference's
``InputError``.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..errors import InputError, ParameterError
from . import timebase
from .controller import ControllerSettings, GuidanceSnapshot
from .frames import NedState
from .guidance import GuidanceParams
from .integrators import STEPPERS
from .model import VesselModel, VesselParams
from .mpc import LosMpc, MpcParams, MpcResult, _Eval, _QpoasesBackend, _quiet_stdout
from .plant import Plant
from .planner import AnytimeMpc, Planner
from .plausibility import OdometryGate, PlausibilityParams
from .stability import StabilityParams, StabilitySet

if TYPE_CHECKING:
    from .simulation import SimConfig, SimResult

_FLOAT_MAX = sys.float_info.max


# --- the MPC through function buffers ----------------------------------------------------------
class _Buffered:
    """A CasADi ``Function`` evaluated through its ``buffer()``: inputs and outputs are numpy
    arrays bound once (dense, column-major), so a call is the evaluation alone."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self.buf, self._trigger = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))

    def __call__(self) -> None:
        self._trigger()


#: compile the engine's functions to native code (C through ``cc``, cached on disk); set
#: ``LOS_MPC_NATIVE=0`` to evaluate them in CasADi's virtual machine instead (the same numbers)
NATIVE_FLAGS = ('-O1', '-shared', '-fPIC')


def native_cache_dir() -> Path:
    """Where compiled functions are kept: ``$LOS_MPC_CACHE`` or ``~/.cache/los_mpc_guidance``."""
    base = os.environ.get('LOS_MPC_CACHE') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'), 'los_mpc_guidance')
    return Path(base) / 'native'


#: how each function of this process is evaluated: name -> 'native' or why it is not
native_status: dict[str, str] = {}


def native(f: ca.Function) -> ca.Function:
    """``f`` as native code: CasADi generates C for it, ``cc`` compiles it once into the cache
    (keyed by a hash of the code, the flags and CasADi's version), and later builds load it.
    C of the same operations gives the same numbers as CasADi's virtual machine (a test checks
    it), 3 to 4 times faster here. Without a compiler, with ``LOS_MPC_NATIVE=0`` or if the
    compilation fails, ``f`` itself (the virtual machine) is returned."""
    name = f.name()
    if os.environ.get('LOS_MPC_NATIVE', '1') == '0':
        native_status[name] = 'virtual machine (LOS_MPC_NATIVE=0)'
        return f
    cc = shutil.which(os.environ.get('CC', 'cc'))
    if cc is None:
        native_status[name] = 'virtual machine (no C compiler)'
        return f
    gen = ca.CodeGenerator(name, {'with_header': False})
    gen.add(f)
    src = gen.dump()
    key = hashlib.sha256('\0'.join([src, ' '.join(NATIVE_FLAGS), ca.__version__]).encode())
    path = native_cache_dir() / f'{name}_{key.hexdigest()[:24]}.so'
    if not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
                c_file = Path(tmp) / f'{name}.c'
                c_file.write_text(src)
                so = Path(tmp) / f'{name}.so'
                subprocess.run([cc, *NATIVE_FLAGS, str(c_file), '-o', str(so), '-lm'],
                               check=True, capture_output=True, timeout=600)
                os.replace(so, path)  # atomic: a concurrent build finds a whole file or none
        except (OSError, subprocess.SubprocessError) as err:
            native_status[name] = f'virtual machine (compiling failed: {err})'
            return f
    try:
        g = ca.external(name, str(path))
    except RuntimeError as err:
        native_status[name] = f'virtual machine (loading failed: {err})'
        return f
    native_status[name] = 'native'
    return g


def _dense(f: ca.Function) -> ca.Function:
    """``f`` rebuilt from its SX expressions with every output dense (the same arithmetic)."""
    sx_in = f.sx_in()
    outs = [ca.densify(o) for o in f.call(sx_in)]
    return ca.Function(f.name() + '_dense', sx_in, outs, {'cse': False})


class BufferedLosMpc(LosMpc):
    """:class:`~.mpc.LosMpc` with its evaluations and QPs called through numpy buffers.

    Same problem (23) with (11)-(12) and (22), same SQP, same qpOASES QP per iteration (the
    same numbers in, so the same iterates): only the Python-side calls are cheaper. Built once;
    :meth:`solve` as in the base class.
    """

    def __init__(self, model: VesselModel, guidance: GuidanceParams,
                 stability: StabilityParams, params: MpcParams | None = None) -> None:
        super().__init__(model, guidance, stability, params)
        if self.params.qp_solver != 'qpoases':
            raise ValueError(f"engine='compiled': mpc.qp_solver = {self.params.qp_solver!r} is "
                             "not supported (only 'qpoases')")
        n = self.params.horizon
        self._val = _Buffered(native(_dense(self._f_val)))
        self._jac = _Buffered(native(_dense(self._f_jac)))
        self._reg = 1e-12 * np.eye(n)
        self._n_r = self._f_val.nnz_out(0)
        self._n_g = self._f_val.nnz_out(1)
        self._new_qp()

    def _new_qp(self) -> None:
        """A new qpOASES solver: CasADi's qpOASES hot-starts each call from the previous one
        (in the same memory, and a memory handed out again keeps its state), so a run that
        reused a solver would depend, to rounding, on the runs before it. A new solver per run
        (about a millisecond) makes every run equal a freshly built solver's."""
        n = self.params.horizon
        self._qp = _QpoasesBackend(n, 4 * n)  # quiet: it prints its banner when created
        solver = self._qp._solver
        with _quiet_stdout():  # and the banner again for the buffer's memory
            self._qpb = _Buffered(solver)
        self._qp_in = dict(zip(solver.name_in(), self._qpb.args))
        self._qp_out = dict(zip(solver.name_out(), self._qpb.res))
        self._qp_in['lbx'][:] = -np.inf
        self._qp_in['ubx'][:] = np.inf
        # A = [J_g; a_lin] column-major: view (n, m) whose row j is column j of A
        self._a_cols = self._qp_in['a'].reshape(n, 4 * n)
        self._a_cols[:, 2 * n:] = self._a_lin.T
        self._h_mat = self._qp_in['h'].reshape(n, n)
        self._qp_fresh = True

    def reset(self) -> None:
        """Forget the warm start and the QP's hot start (see :meth:`_new_qp`)."""
        super().reset()
        self._new_qp()

    def _evaluate(self, w: np.ndarray, par: np.ndarray, jacobians: bool) -> _Eval:
        b = self._jac if jacobians else self._val
        b.args[0][:] = w
        b.args[1][:] = par
        b()
        out = b.res
        r, g, delta, y = out[0].copy(), out[1].copy(), out[2].copy(), out[3].copy()
        n = self.params.horizon
        jr = jg = None
        if jacobians:
            jr = out[4].reshape(n, self._n_r).T.copy()
            jg = out[5].reshape(n, self._n_g).T.copy()
        # the base class's violation, with array methods (fewer Python-level calls)
        d1 = delta[1:]
        viol = max(0.0, -float(g.min()), float(d1.max()) - self._delta_hi,
                   self._delta_lo - float(d1.min()), float(abs(w).max()) - self._mu_max)
        return _Eval(w=w, r=r, g=g, delta=delta, y=y, jr=jr, jg=jg, cost=float(r @ r),
                     violation=viol)

    def _qp_step(self, e: _Eval, delta0: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The base class's Gauss-Newton QP (same matrices and bounds), written into the
        qpOASES buffers."""
        n = self.params.horizon
        assert e.jr is not None and e.jg is not None
        q = self._qp_in
        self._h_mat[:] = (e.jr.T @ e.jr + self._reg).T  # column-major, as DM(h) stores it
        q['g'][:] = e.jr.T @ e.r
        cum = self._lower_sum @ e.w
        ts = self.params.sample_time
        self._a_cols[:, :2 * n] = e.jg.T
        lba, uba = q['lba'], q['uba']
        lba[:2 * n] = -e.g
        lba[2 * n:3 * n] = (self._delta_lo - delta0 - cum) / ts
        lba[3 * n:] = -self._mu_max - e.w
        uba[:2 * n] = 1e20  # np.minimum(inf, 1e20), as the base backend passes it
        uba[2 * n:3 * n] = np.minimum((self._delta_hi - delta0 - cum) / ts, 1e20)
        uba[3 * n:] = np.minimum(self._mu_max - e.w, 1e20)
        if self._qp_fresh:  # and may print when a memory is first used
            with _quiet_stdout():
                self._qpb()
            self._qp_fresh = False
        else:
            self._qpb()
        if not self._qpb.buf.stats().get('success', False):
            return None
        return self._qp_out['x'].copy(), self._qp_out['lam_a'][:2 * n].copy()


@lru_cache(maxsize=16)
def cached_mpc(vessel: VesselParams, guidance: GuidanceParams, stability: StabilityParams,
               params: MpcParams) -> BufferedLosMpc:
    """A :class:`BufferedLosMpc` per (nominal vessel, guidance, stability set, MPC settings),
    built once per process (a campaign's runs share it; :func:`simulate_compiled` resets its
    warm start before each run, so runs stay independent and reproducible)."""
    return BufferedLosMpc(VesselModel(vessel), guidance, stability, params)


# --- the steps between two samples ------------------------------------------------------------
#: the numeric inputs of one control step, in order (see :func:`_parameters`)
PARAM_NAMES = (
    # autopilot's (nominal) model: F_u, F_r, X(u), Y(u), thrust_from_tau, actuator limits
    'fu_a', 'fu_b', 'fu_c', 'fr_uv', 'fr_ur', 'fr_v', 'fr_r', 'x1', 'x0', 'y1', 'y0',
    'gi00', 'gi01', 'gi10', 'gi11', 'lim_u', 'lim_r',
    # guidance (4)-(5)
    'u_d', 'k_u', 'k_psi', 'k_r',
    # Theorem 1 (7)-(12)
    'x_d', 'y_d', 'alpha', 'delta_bar', 'delta1', 'delta2',
    # path
    'path_x0', 'path_y0', 'path_c', 'path_s', 'course',
    # plant model (2): M_P, D_P, B_P, M_P^-1 (row-major), its limits, current, steps
    *[f'mp{i}{j}' for i in range(3) for j in range(3)],
    *[f'dp{i}{j}' for i in range(3) for j in range(3)],
    *[f'bp{i}{j}' for i in range(3) for j in range(2)],
    *[f'mi{i}{j}' for i in range(3) for j in range(3)],
    'plim_u', 'plim_r', 'cur_n', 'cur_e', 'period', 'dt',
    # the odometry gate (plausibility.py), speeds with a 0.1 % margin (inf: no gate)
    'gate_position', 'gate_speed', 'gate_yaw_rate', 'gate_jump_speed', 'gate_jump_tol',
)

#: per-step outputs (rows of the record block): the state at the step, what the autopilot
#: computed there, whether mu left the admissible interval, and whether the gate's rules hold
#: (with a margin) for this step's fix and for the move to the next one
RECORD = ('x', 'y_ned', 'psi', 'u', 'v', 'r', 'cross_track', 'delta', 'mu', 'thrust_u',
          'thrust_r', 'violation', 'plausible')


def _parameters(cfg: 'SimConfig', nominal: VesselModel, plant: VesselModel,
                stability: StabilitySet | None) -> np.ndarray:
    """The values of :data:`PARAM_NAMES` for one run, computed by the same Python code the
    reference objects use (so the same floats)."""
    g, path = cfg.guidance, cfg.path
    fu, fr, gi = nominal._fu, nominal._fr, nominal._gi
    vp, pp = nominal.params, plant.params
    if stability is not None:
        sp_ = stability.params
        st = [stability.x_d, stability.y_d, sp_.alpha, sp_.delta_bar, sp_.delta1, sp_.delta2]
    else:
        st = [1.0, 1.0, 0.5, 1.0, 1.0, 2.0]  # unused in constant mode
    cur = cfg.current_ned if cfg.current_ned is not None else (0.0, 0.0)
    gp = cfg.plausibility
    inf = math.inf
    gate = ([gp.max_position, 0.999 * gp.max_speed, gp.max_yaw_rate, 0.999 * gp.max_speed,
             0.999 * gp.jump_tolerance] if gp is not None else [inf, inf, inf, inf, inf])
    vals = [*fu, *fr, nominal.x1, nominal.x0, nominal.y1, nominal.y0,
            gi[0][0], gi[0][1], gi[1][0], gi[1][1], vp.max_thrust_u, vp.max_thrust_r,
            g.u_d, g.k_u, g.k_psi, g.k_r, *st,
            path.x0, path.y0, math.cos(path.course), math.sin(path.course), path.course,
            *[x for row in plant._mp for x in row], *[x for row in plant._dp for x in row],
            *[x for row in plant._bp for x in row], *[x for row in plant._mi for x in row],
            pp.max_thrust_u, pp.max_thrust_r, float(cur[0]), float(cur[1]),
            cfg.control_period, cfg.dt, *gate]
    assert len(vals) == len(PARAM_NAMES)
    return np.array(vals, dtype=float)


def _wrap(a: Any) -> Any:
    """:func:`.guidance.wrap_angle` in CasADi: Python's float ``%`` (fmod, then + 2 pi when
    negative), minus pi, and the 2-pi correction."""
    two_pi = 2.0 * math.pi
    m = ca.fmod(a + math.pi, two_pi)
    m = ca.if_else(m < 0.0, m + two_pi, m)
    w = m - math.pi
    return ca.if_else(w >= math.pi, w - two_pi, w)


def _clip(x: Any) -> Any:
    return ca.fmin(ca.fmax(x, -_FLOAT_MAX), _FLOAT_MAX)


def _roots(y: Any, delta: Any, p: dict[str, Any]) -> tuple[Any, Any]:
    """:meth:`.stability.StabilitySet._roots`: the roots lambda1 < 0 < lambda2 of q (7) with
    kappa (8), scaled by p = hypot(Delta, y), same operations."""
    xd, yd, ud = p['x_d'], p['y_d'], p['u_d']
    pp = ca.hypot(delta, y)
    t = delta / pp
    k = delta * delta * (2.0 * delta * yd - 3.0 * xd) / (xd * xd * ud)  # (8)
    kp = 6.0 * delta * (delta * yd - xd) / (xd * xd * ud)
    kx = k * xd
    a2 = delta - kx * ud * (t / pp)
    big_a = kx * kx
    b = -2.0 * ud * kp + 2.0 * a2 * (kx / pp) / pp
    c = 4.0 * ud * k * (yd - xd * t * (t / pp)) - a2 * (a2 / pp)
    disc = b * b + 4.0 * (big_a / pp / pp) * (c / pp)
    s = ca.sqrt(disc)
    den_n = s - b
    f_n = den_n / (2.0 * big_a)
    den_p = b + s
    f_p = den_p / (2.0 * big_a)
    neg = b <= 0.0
    l1 = ca.if_else(neg, -(((f_n * pp) * pp) * pp), -2.0 * c / den_p)
    l2 = ca.if_else(neg, 2.0 * c / den_n, ((f_p * pp) * pp) * pp)
    return l1, l2


def _step_function(n_sub: int, integrator: str, constant: bool, clamp: bool) -> ca.Function:
    """One control step as an SX function ``(carry, dt_next, mu_cmd, par) -> (carry', rec)``.

    ``carry = [x, y, psi, u, v, r, Delta, mu_prev]`` at t_k with Delta already at t_k.
    Order (as :meth:`.controller.GuidanceController.control` and :meth:`.plant.Plant.advance`,
    then :meth:`~.controller.GuidanceController.advance` at t_{k+1})::

        y = -(x - x0) sin chi_p + (y - y0) cos chi_p,  psi_rel = wrap(psi - chi_p)
        mu = clamp(mu_cmd, admissible interval at (y, Delta) for one period)   (11)-(12)
        (T_u, T_r) = saturate((4)-(6) at (y, psi_rel, u, v, r, Delta, mu))
        n_sub plant steps of (1)-(2) with T held
        Delta <- clamp(Delta + dt_next mu, Delta1, Delta2)                     (22b), (11)
    """
    carry = ca.SX.sym('carry', 8)
    dt_next = ca.SX.sym('dt_next')
    mu_cmd = ca.SX.sym('mu_cmd')
    par = ca.SX.sym('par', len(PARAM_NAMES))
    p = {name: par[i] for i, name in enumerate(PARAM_NAMES)}
    x, yn, psi, u, v, r, delta = (carry[i] for i in range(7))
    # path errors and relative heading (guidance.StraightPath)
    dx, dy = x - p['path_x0'], yn - p['path_y0']
    y = -dx * p['path_s'] + dy * p['path_c']
    psi_rel = _wrap(psi - p['course'])
    viol = ca.SX(0.0)
    if constant:
        mu = ca.SX(0.0)
    else:
        # DeltaIntegrator.choose with StabilitySet.admissible_mu(y, Delta, period)
        l1, l2 = _roots(y, delta, p)
        l1 = ca.fmax(l1, -_FLOAT_MAX)
        l2 = ca.fmin(l2, _FLOAT_MAX)
        low = p['alpha'] * l1
        high = p['alpha'] * l2
        low = ca.fmax(low, -p['delta_bar'])
        high = ca.fmin(high, p['delta_bar'])
        low = ca.fmax(low, _clip((p['delta1'] - delta) / p['period']))
        high = ca.fmin(high, _clip((p['delta2'] - delta) / p['period']))
        mu = ca.fmin(ca.fmax(mu_cmd, low), high) if clamp else mu_cmd
        mu = ca.fmin(ca.fmax(mu, -p['delta_bar']), p['delta_bar'])
        inside = ca.logic_and(low - 1e-9 <= mu, mu <= high + 1e-9)
        viol = ca.if_else(inside, 0.0, 1.0)
    # Autopilot.compute: (1b), (3a) under (4), (3b), LOS (6), (4), (5)
    s, c = ca.sin(psi_rel), ca.cos(psi_rel)
    y_dot = u * s + v * c  # (1b)
    u_err = u - p['u_d']
    f_u = p['fu_a'] * v * r + p['fu_b'] * r * r + p['fu_c'] * u
    tau_u = -f_u - p['k_u'] * u_err  # (4)
    u_dot = -p['k_u'] * u_err
    v_dot = (p['y1'] * u + p['y0']) * v + (p['x1'] * u + p['x0']) * r  # (3b)
    y_ddot = u_dot * s + u * c * r + v_dot * c - v * s * r
    sc = ca.fmax(ca.fabs(y), delta)  # los_reference, scaled
    yh, dh = y / sc, delta / sc
    sd = sc * (dh * dh + yh * yh)
    rate = (dh * y_dot - yh * mu) / sd
    drate = 2.0 * (dh * mu + yh * y_dot) / sd
    psi_d_dot = -rate
    psi_d_ddot = -(dh * y_ddot - yh * 0.0) / sd + rate * drate
    psi_d = -ca.atan2(y, delta)
    err = _wrap(psi_rel - psi_d)
    f_r = p['fr_uv'] * u * v + p['fr_ur'] * u * r + p['fr_v'] * v + p['fr_r'] * r
    tau_r = -f_r + psi_d_ddot - p['k_psi'] * err - p['k_r'] * (r - psi_d_dot)  # (5)
    t_u = p['gi00'] * tau_u + p['gi01'] * tau_r
    t_r = p['gi10'] * tau_u + p['gi11'] * tau_r
    t_u = ca.fmin(ca.fmax(t_u, -p['lim_u']), p['lim_u'])  # the autopilot's saturation
    t_r = ca.fmin(ca.fmax(t_r, -p['lim_r']), p['lim_r'])
    pt_u = ca.fmin(ca.fmax(t_u, -p['plim_u']), p['plim_u'])  # the plant's
    pt_r = ca.fmin(ca.fmax(t_r, -p['plim_r']), p['plim_r'])

    def mp(i: int, j: int) -> Any:
        return p[f'mp{i}{j}']

    def dp(i: int, j: int) -> Any:
        return p[f'dp{i}{j}']

    def bp(i: int, j: int) -> Any:
        return p[f'bp{i}{j}']

    def mi(i: int, j: int) -> Any:
        return p[f'mi{i}{j}']

    def rhs(xv: Any) -> Any:
        """plant_rhs: (1) with the current, and VesselModel.nu_dot (2)."""
        ps, uu, vv, rr = xv[2], xv[3], xv[4], xv[5]
        cp, sp_ = ca.cos(ps), ca.sin(ps)
        x_dot = uu * cp - vv * sp_ + p['cur_n']
        y_dot_ = uu * sp_ + vv * cp + p['cur_e']
        c13 = -mp(1, 1) * vv - mp(1, 2) * rr
        c23 = mp(0, 0) * uu
        f0 = (bp(0, 0) * pt_u + bp(0, 1) * pt_r - c13 * rr - dp(0, 0) * uu - dp(0, 1) * vv
              - dp(0, 2) * rr)
        f1 = (bp(1, 0) * pt_u + bp(1, 1) * pt_r - c23 * rr - dp(1, 0) * uu - dp(1, 1) * vv
              - dp(1, 2) * rr)
        f2 = (bp(2, 0) * pt_u + bp(2, 1) * pt_r + c13 * uu + c23 * vv
              - dp(2, 0) * uu - dp(2, 1) * vv - dp(2, 2) * rr)
        return ca.vertcat(x_dot, y_dot_, rr,
                          mi(0, 0) * f0 + mi(0, 1) * f1 + mi(0, 2) * f2,
                          mi(1, 0) * f0 + mi(1, 1) * f1 + mi(1, 2) * f2,
                          mi(2, 0) * f0 + mi(2, 1) * f1 + mi(2, 2) * f2)

    xs = carry[:6]
    stepper = STEPPERS[integrator]
    for _ in range(n_sub):
        xs = stepper(rhs, xs, p['dt'])
    if constant:
        new_delta = delta
    else:
        new_delta = ca.fmin(ca.fmax(delta + dt_next * mu, p['delta1']), p['delta2'])
    out_carry = ca.vertcat(xs, new_delta, mu)
    # OdometryGate's rules on this fix (position, speed, yaw rate) and on the move to the
    # next one (the jump rule, between fixes one control period apart); NaN fails them all
    moved = ca.hypot(xs[0] - x, xs[1] - yn)
    ok = ca.logic_and(ca.logic_and(ca.fabs(x) <= p['gate_position'],
                                   ca.fabs(yn) <= p['gate_position']),
                      ca.logic_and(ca.hypot(u, v) <= p['gate_speed'],
                                   ca.fabs(r) <= p['gate_yaw_rate']))
    ok = ca.logic_and(ok, moved <= p['gate_jump_speed'] * dt_next + p['gate_jump_tol'])
    rec = ca.vertcat(carry[:6], y, delta, mu, t_u, t_r, viol, ca.if_else(ok, 1.0, 0.0))
    return ca.Function('los_step', [carry, dt_next, mu_cmd, par], [out_carry, rec])


@lru_cache(maxsize=32)
def _sample_function(n_steps: int, n_sub: int, integrator: str, constant: bool,
                     clamp: bool) -> ca.Function:
    """``n_steps`` control steps as one function (``mapaccum`` of :func:`_step_function`):
    ``(carry0, dt_next[1 x n], mu_cmd, par) -> (carries[8 x n], records[6 x n])``."""
    step = _step_function(n_sub, integrator, constant, clamp)
    acc = step.mapaccum('los_sample_acc', n_steps)
    carry = ca.MX.sym('carry', 8)
    dts = ca.MX.sym('dt_next', 1, n_steps)
    mu_cmd = ca.MX.sym('mu_cmd')
    par = ca.MX.sym('par', len(PARAM_NAMES))
    outs = acc(carry, dts, ca.repmat(mu_cmd, 1, n_steps), ca.repmat(par, 1, n_steps))
    name = f'los_sample_{n_steps}_{n_sub}_{integrator}_{int(constant)}{int(clamp)}'
    return native(ca.Function(name, [carry, dts, mu_cmd, par], outs))


class SampleStepper:
    """The control steps between two MPC samples as one compiled evaluation.

    Built once per structure (steps per sample, plant steps per control step, integrator,
    constant-Delta mode, per-step clamp); the numbers are inputs. :meth:`run` integrates
    ``n`` steps from ``carry`` with ``mu_cmd`` held.
    """

    def __init__(self, n_sub: int, integrator: str, constant: bool, clamp: bool,
                 par: np.ndarray) -> None:
        self._key = (n_sub, integrator, constant, clamp)
        self._par = par
        self._bufs: dict[int, _Buffered] = {}

    def _buffer(self, n: int) -> _Buffered:
        b = self._bufs.get(n)
        if b is None:
            b = _Buffered(_sample_function(n, *self._key))
            b.args[3][:] = self._par
            self._bufs[n] = b
        return b

    def run(self, carry: np.ndarray, dt_next: np.ndarray, mu_cmd: float
            ) -> tuple[np.ndarray, np.ndarray]:
        """``(carries (n, 8), records (n, len(RECORD)))``: the state after each step (Delta
        advanced to the next instant) and each step's :data:`RECORD`."""
        n = len(dt_next)
        b = self._buffer(n)
        b.args[0][:] = carry
        b.args[1][:] = dt_next
        b.args[2][0] = mu_cmd
        b()
        return b.res[0].reshape(n, 8), b.res[1].reshape(n, len(RECORD))


# --- the run -----------------------------------------------------------------------------------
@dataclass
class EngineTimes:
    """Where a compiled run's wall time went (s): the MPC samples (planner, solve, checks),
    the compiled steps between them (with the gate's flags) and the whole run."""

    mpc_s: float = 0.0
    steps_s: float = 0.0
    total_s: float = 0.0


def check_supported(cfg: 'SimConfig', mpc: LosMpc | None) -> None:
    """Raise ``ValueError`` naming the first option the compiled engine does not run."""
    if cfg.route is not None:
        raise ValueError("engine='compiled' does not support sim.route (a route of waypoints: "
                         "leg switches and the planner tick at a switch); use "
                         "engine='reference'")
    if cfg.guidance.mode != 'los':
        raise ValueError(f"engine='compiled' does not support guidance.mode = "
                         f"{cfg.guidance.mode!r} (only 'los'); use engine='reference'")
    if cfg.wire_frames:
        raise ValueError("engine='compiled' does not support sim.wire_frames = True (the "
                         "stack's ENU/FLU round trip); use engine='reference'")
    if cfg.delta_mode == 'mpc' and not cfg.mu_timeout > cfg.mpc.sample_time + 1e-6:
        raise ValueError(f"engine='compiled' does not support sim.mu_timeout = "
                         f'{cfg.mu_timeout} <= mpc.sample_time = {cfg.mpc.sample_time} (mu '
                         "could go stale before the next sample); use engine='reference'")
    if cfg.delta_mode == 'mpc' and cfg.mpc.qp_solver != 'qpoases':
        raise ValueError(f"engine='compiled' does not support mpc.qp_solver = "
                         f"{cfg.mpc.qp_solver!r} (only 'qpoases'); use engine='reference'")
    if mpc is not None and cfg.delta_mode == 'constant':
        raise ValueError("engine='compiled' does not take an mpc with sim.delta_mode = "
                         "'constant' (the reference then applies the mpc's stability set to "
                         "the constant Delta); pass mpc=None")
    if mpc is not None and not isinstance(mpc, BufferedLosMpc):
        raise ValueError("engine='compiled' needs mpc = a BufferedLosMpc (or None: built and "
                         'cached by the engine), not a plain LosMpc')


def _replay_gate(gate_params: PlausibilityParams, xs: np.ndarray, t: np.ndarray,
                 prev: tuple[np.ndarray, float] | None) -> None:
    """The reference's odometry checks (:meth:`.controller.GuidanceController.on_odometry`,
    :class:`~.plausibility.OdometryGate`) over the fixes ``xs`` (n, 6) at times ``t``, from
    the previous accepted fix ``prev``: raises the reference's ``InputError`` at the first
    fix it rejects. Run only where the compiled step's ``plausible`` flag (the same rules
    with a 0.1 % margin) is false."""
    gate = OdometryGate(gate_params)
    if prev is not None:
        gate.check(NedState(*(float(c) for c in prev[0])), prev[1])
    for k in range(len(t)):
        vals = tuple(float(c) for c in xs[k]) + (float(t[k]),)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f'odometry has a non-finite field or stamp: {vals}')
        gate.check(NedState(*vals[:6]), vals[6])


def simulate_compiled(cfg: 'SimConfig', progress: Any = None, mpc: LosMpc | None = None,
                      times: EngineTimes | None = None) -> 'SimResult':
    """:func:`.simulation.simulate` with ``engine='compiled'`` (see the module docstring);
    ``times``, if given, is filled with where the wall time went.

    One run at a time per solver: the cached solver (``mpc=None``) is shared by the runs of a
    process, so run them one after another (or in separate processes), not on threads.
    """
    from .simulation import SimResult, _initial_state

    check_supported(cfg, mpc)
    wall0 = time.perf_counter()
    nominal = VesselModel(cfg.vessel)
    plant_model = nominal if cfg.plant_vessel is None else VesselModel(cfg.plant_vessel)
    use_mpc = cfg.delta_mode == 'mpc'
    anytime: AnytimeMpc | None = None
    planner: Planner | None = None
    stability: StabilitySet | None = None
    if use_mpc:
        if mpc is None:
            mpc = cached_mpc(cfg.vessel, cfg.guidance, cfg.stability, cfg.mpc)
        mpc.reset()
        anytime = AnytimeMpc(mpc)
        planner = Planner(mpc.stability, cfg.path, cfg.mpc.sample_time, cfg.mpc.horizon)
        stability = mpc.stability
        if not stability.delta_in_bounds(cfg.delta0, 0.0):
            p = stability.params
            raise ParameterError(f'initial Delta = {cfg.delta0} must lie in [Delta1, Delta2] = '
                                 f'[{p.delta1}, {p.delta2}] (11)')
    h = cfg.control_period
    # the reference's objects validate the same inputs: build them for their checks only
    ControllerSettings(period=h, clamp_per_step=cfg.clamp_per_step, mu_timeout=cfg.mu_timeout,
                       odom_timeout=cfg.odom_timeout)
    plant = Plant(plant_model, _initial_state(cfg), cfg.dt, cfg.plant_integrator,
                  cfg.current_ned)
    n_sub = plant.steps_in(h)
    tick_ns = timebase.period_ns(1.0 / h)
    n_ticks = int(round(cfg.duration / h))
    per_block = int(round(cfg.mpc.sample_time / h)) if use_mpc else max(1, int(round(1.0 / h)))
    par = _parameters(cfg, nominal, plant_model, stability)
    stepper = SampleStepper(n_sub, cfg.plant_integrator, not use_mpc, cfg.clamp_per_step, par)

    ns = np.arange(n_ticks + 1, dtype=np.int64) * tick_ns
    t_all = (ns // 1_000_000_000).astype(float) + 1e-9 * (ns % 1_000_000_000).astype(float)
    dt_next = np.diff(t_all)  # GuidanceController.advance: now - t_last

    rec = np.empty((n_ticks + 1, 12))
    rec[:, 0] = t_all
    samples: list[tuple[float, float, float, float]] = []
    statuses: list[str] = []
    solve_ms: list[float] = []
    results: list[MpcResult] = []
    viol_samples = 0
    viol_steps = 0
    carry = np.concatenate([plant.state, [cfg.delta0, 0.0]])
    prev: tuple[np.ndarray, float] | None = None
    t_mpc = t_steps = 0.0
    next_progress = 0.0
    mu_cmd = 0.0
    k = 0
    while k <= n_ticks:
        t = float(t_all[k])
        if use_mpc and k < n_ticks:
            assert planner is not None and anytime is not None and mpc is not None
            t0 = time.perf_counter()
            odom = (NedState(*(float(c) for c in carry[:6])), t)
            _, y_k = cfg.path.errors(odom[0].x, odom[0].y)
            snap = GuidanceSnapshot(t, float(carry[6]), float(carry[7]), y_k)
            req = planner.request(t, odom, snap)
            if isinstance(req, MpcResult):
                res = req
                l1 = l2 = math.nan
            else:
                got = anytime.solve(req, budget_s=cfg.mpc_budget_s)
                assert got is not None
                res = got
                l1, l2 = req.bounds.lambda1, req.bounds.lambda2
            if not math.isfinite(res.mu):
                raise InputError(f'non-finite mu ({res.mu})')
            mu_cmd = float(res.mu)
            samples.append((t, res.mu, l1, l2))
            statuses.append(res.status.value)
            solve_ms.append(res.solve_time_s * 1e3)
            results.append(res)
            if not mpc.stability.check_mu(snap.cross_track, snap.delta, res.mu,
                                          cfg.mpc.sample_time):
                viol_samples += 1
            t_mpc += time.perf_counter() - t0
        t0 = time.perf_counter()
        n = min(per_block, n_ticks - k) if k < n_ticks else 1
        dts = dt_next[k:k + n] if k < n_ticks else np.zeros(1)
        carries, recs = stepper.run(carry, dts, mu_cmd)
        if cfg.plausibility is not None and not recs[:, 12].all():
            # a rule may fail at a fix of this sample or at the next one: replay them exactly
            last = k + n if k + n <= n_ticks and k < n_ticks else k + n - 1
            fixes = np.vstack([recs[:, :6], carries[-1:, :6]])[:last - k + 1]
            _replay_gate(cfg.plausibility, fixes, t_all[k:last + 1], prev)
        if not np.isfinite(recs[:, :11]).all():
            bad = int(np.argmax(~np.isfinite(recs[:, :11]).all(axis=1)))
            raise InputError(f"engine='compiled': the control law cannot use the state at "
                             f't = {t_all[k + bad]} s ({recs[bad, :6].tolist()}); the reference '
                             "engine zeroes the commands there (use engine='reference')")
        rec[k:k + n, 1:12] = recs[:, :11]
        viol_steps += int(recs[:, 11].sum())
        prev = (recs[-1, :6].copy(), float(t_all[k + n - 1]))
        carry = carries[-1].copy()
        t_steps += time.perf_counter() - t0
        if k == n_ticks:
            break
        k += n
        if progress is not None:
            while next_progress <= t_all[k - 1] and next_progress < cfg.duration:
                progress(next_progress, cfg.duration)
                next_progress += 1.0
    if progress is not None:
        progress(cfg.duration, cfg.duration)

    wall = time.perf_counter() - wall0
    if times is not None:
        times.mpc_s, times.steps_s, times.total_s = t_mpc, t_steps, wall
    return SimResult.from_records(cfg, rec, samples, statuses, solve_ms,
                                  (viol_samples, viol_steps) if use_mpc else None, wall, results)


__all__ = ['BufferedLosMpc', 'SampleStepper', 'EngineTimes', 'cached_mpc', 'check_supported',
           'simulate_compiled']

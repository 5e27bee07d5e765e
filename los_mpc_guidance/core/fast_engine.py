"""The compiled headless engine: ``simulate(cfg, engine='compiled')``.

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
  same step sizes. The step is composed of the laws the reference objects call
  (:mod:`.laws`: path errors, LOS or ILOS, the admissible interval and its roots, the
  autopilot, the actuator limits, the vessel model, the wire's heading round trip), evaluated
  over CasADi instead of floats, so it agrees with the reference to rounding (CasADi's
  ``hypot``, ``fmod`` and ``atan2`` against ``math``'s).
- **The MPC** is :class:`~.mpc.LosMpc` on its ``'buffered'`` backend (:mod:`.mpc_backend`; same SX
  residuals, constraints and Jacobians, same Gauss-Newton SQP, same qpOASES QPs), called through
  CasADi function buffers instead of keyword calls returning ``DM`` (most of a solve's time was the
  conversions, not the arithmetic). Every mu still leaves through :class:`~.planner.AnytimeMpc`
  and :meth:`~.stability.StabilitySet.check_mu`, as in the reference. Each run starts from a
  new qpOASES solver, so runs do not depend on the runs before them.
- **Native code**: those functions (the sample's steps, the MPC's values and Jacobians) are
  compiled to C once per machine (:func:`native`: CasADi's code generator and ``cc``, cached
  on disk under :func:`native_cache_dir`); the same operations, so the same numbers as
  CasADi's virtual machine, which is used when no compiler is found or ``LOS_MPC_NATIVE=0``.

It runs routes, ILOS (the integral state is carried from step to step), currents, model
mismatch, the paper-faithful mode, a constant Delta and the stack twin (``wire_frames``: the
heading the nodes receive through the ENU quaternion). On a route, a block of steps ends at the
first instant the switching rule fires (:class:`~.route.RouteTracker`, evaluated on the
block's positions); there the leg's numbers change, mu is 0 and the ILOS integral reset until
the planner's solve at the switch instant, as in the reference; the rest of that sample runs
one step at a time; after the end with ``end_of_route: stop`` a step with zero thrust runs.
Not supported (a ``ValueError`` names the option): a ``mu_timeout`` shorter than the MPC's
sample time (mu would go stale inside a sample), ``mpc.qp_solver = 'osqp'`` and an ``mpc``
not on the buffered backend, and odometry noise (``sim.noise``; the reference
engine runs them all). A state the control law cannot represent (non-finite commands: the
reference then zeroes the commands and counts it) raises
:class:`~los_mpc_guidance.errors.InputError` here. The plausibility gate on odometry is a flag
of each compiled step (its rules with a 0.1 % margin); where one is down, the reference's
:class:`~.plausibility.OdometryGate` replays the sample and raises the reference's
``InputError``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError, ParameterError
from . import laws, timebase
from .controller import ControllerSettings, GuidanceSnapshot
from .frames import NedState, odometry_fields
from .guidance import GuidanceParams
from .integrators import STEPPERS
from .model import VesselModel, VesselParams
from .mpc import LosMpc, MpcParams
from .native import NATIVE_FLAGS, Buffered as _Buffered, dense as _dense, native
from .native import native_cache_dir, native_status
from .plant import Plant
from .planner import AnytimeMpc, Planner
from .plausibility import OdometryGate, PlausibilityParams
from .route import RouteTracker
from .sim_types import SampleLog, SimConfig, SimResult, initial_state, vessel_models
from .stability import StabilityParams, StabilitySet


# --- the MPC on its buffered backend ------------------------------------------------------------
def BufferedLosMpc(model: VesselModel, guidance: GuidanceParams,  # noqa: N802 - a former class
                   stability: StabilityParams, params: MpcParams | None = None) -> LosMpc:
    """:class:`~.mpc.LosMpc` on its ``'buffered'`` backend (:mod:`.mpc_backend`), as the compiled
    engine runs it: same problem (23) with (11)-(12) and (22), same SQP, same qpOASES QPs, only
    the calls cheaper. ``mpc.qp_solver`` must be ``'qpoases'`` (``ValueError`` otherwise)."""
    p = params if params is not None else MpcParams()
    if p.qp_solver != 'qpoases':
        raise ValueError(f"engine='compiled': mpc.qp_solver = {p.qp_solver!r} is "
                         "not supported (only 'qpoases')")
    return LosMpc(model, guidance, stability, p, backend='buffered')


@lru_cache(maxsize=16)
def cached_mpc(vessel: VesselParams, guidance: GuidanceParams, stability: StabilityParams,
               params: MpcParams) -> LosMpc:
    """A :class:`~.mpc.LosMpc` on the buffered backend per (nominal vessel, guidance, stability
    set, MPC settings), built once per process (a campaign's runs share it;
    :func:`simulate_compiled` resets its warm start and its QP solver before each run, so runs
    stay independent and reproducible)."""
    return BufferedLosMpc(VesselModel(vessel), guidance, stability, params)


# --- the steps between two samples ------------------------------------------------------------
#: the coefficient blocks of one control step, in order: the autopilot's (nominal) model, the
#: guidance, Theorem 1's set, the path and the plant's model (:mod:`.laws`)
_BLOCKS: tuple[tuple[str, type[laws.Coeffs]], ...] = (
    ('nominal', laws.VesselCoeffs), ('guidance', laws.GuidanceCoeffs),
    ('stability', laws.StabilityCoeffs), ('path', laws.PathCoeffs), ('plant', laws.VesselCoeffs))

#: the numeric inputs besides the blocks: the current (m/s), the control period and the plant
#: step (s), the odometry gate (plausibility.py; speeds with a 0.1 % margin, inf: no gate)
_EXTRA = ('cur_n', 'cur_e', 'period', 'dt', 'gate_position', 'gate_speed', 'gate_yaw_rate',
          'gate_jump_speed', 'gate_jump_tol')

#: the numeric inputs of one control step, in order (see :func:`_parameters`)
PARAM_NAMES = tuple(f'{b}.{n}' for b, c in _BLOCKS for n in c.names()) + _EXTRA

#: the carry from one control step to the next: the plant state at t_k, Delta at t_k, the mu
#: applied before and the ILOS integral state (s; 0 in LOS mode)
CARRY = ('x', 'y_ned', 'psi', 'u', 'v', 'r', 'delta', 'mu_prev', 'y_int')

#: per-step outputs (rows of the record block): the state at the step, what the autopilot
#: computed there, whether mu left the admissible interval, whether the gate's rules hold
#: (with a margin) for this step's fix and for the move to the next one, and y_int
RECORD = ('x', 'y_ned', 'psi', 'u', 'v', 'r', 'cross_track', 'delta', 'mu', 'thrust_u',
          'thrust_r', 'violation', 'plausible', 'y_int')


def _parameters(cfg: SimConfig, nominal: VesselModel, plant: VesselModel,
                stability: StabilitySet | None) -> np.ndarray:
    """The values of :data:`PARAM_NAMES` for one run: the coefficients the reference objects
    hold (so the same floats)."""
    if stability is not None:
        st = stability.coeffs
    else:  # unused in constant mode
        st = laws.StabilityCoeffs(1.0, 1.0, cfg.guidance.u_d, 0.5, 1.0, 1.0, 2.0)
    cur = cfg.current_ned if cfg.current_ned is not None else (0.0, 0.0)
    gp = cfg.plausibility
    inf = math.inf
    gate = ([gp.max_position, 0.999 * gp.max_speed, gp.max_yaw_rate, 0.999 * gp.max_speed,
             0.999 * gp.jump_tolerance] if gp is not None else [inf, inf, inf, inf, inf])
    vals = [*nominal.coeffs.vector(), *cfg.guidance.coeffs().vector(), *st.vector(),
            *cfg.path.coeffs.vector(), *plant.coeffs.vector(),
            float(cur[0]), float(cur[1]), cfg.control_period, cfg.dt, *gate]
    assert len(vals) == len(PARAM_NAMES)
    return np.array(vals, dtype=float)


def _split(par: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The coefficient blocks (name -> :class:`.laws.Coeffs`) and the extra inputs (name ->
    value) of a parameter vector."""
    blocks: dict[str, Any] = {}
    i = 0
    for name, cls in _BLOCKS:
        n = len(cls.names())
        blocks[name] = cls.from_vector([par[j] for j in range(i, i + n)])
        i += n
    return blocks, {name: par[i + j] for j, name in enumerate(_EXTRA)}


def _step_function(n_sub: int, integrator: str, constant: bool, clamp: bool,
                   ilos: bool = False, wire: bool = False, stopped: bool = False
                   ) -> ca.Function:
    """One control step as an SX function ``(carry, dt_next, mu_cmd, par) -> (carry', rec)``,
    composed of the laws the reference objects call (:mod:`.laws`).

    ``carry`` (:data:`CARRY`) at t_k with Delta already at t_k. Order (as
    :meth:`.controller.GuidanceController.control` and :meth:`.plant.Plant.advance`, then
    :meth:`~.controller.GuidanceController.advance` at t_{k+1})::

        odometry: the plant state (``wire``: its heading through the wire's ENU quaternion)
        y = path error, psi_rel = wrap(psi - chi_p), e = y (+ sigma y_int in ILOS mode)
        mu = clamp(mu_cmd, admissible interval at (e, Delta) for one period)   (11)-(12)
        (T_u, T_r) = saturate((4)-(5) with LOS (6) or ILOS at (y, psi_rel, u, v, r, Delta, mu))
        n_sub plant steps of (1)-(2) with T held (saturated to the plant's limits)
        Delta <- clamp(Delta + dt_next mu, Delta1, Delta2)                     (22b), (11)
        y_int <- y_int + dt_next y_int_dot

    ``stopped``: the end of a route with ``end_of_route: stop``: zero thrust, mu = 0 (Delta
    and y_int held), nothing counted.
    """
    ops = laws.SX
    carry = ca.SX.sym('carry', len(CARRY))
    dt_next = ca.SX.sym('dt_next')
    mu_cmd = ca.SX.sym('mu_cmd')
    par = ca.SX.sym('par', len(PARAM_NAMES))
    b, p = _split(par)
    nom, g, st, path, plant = (b[k] for k, _ in _BLOCKS)
    x, yn, psi, u, v, r, delta, _, y_int = (carry[i] for i in range(len(CARRY)))
    psi_odom = laws.wire_heading(psi, ops) if wire else psi
    _, y = laws.path_errors(x, yn, path)
    psi_rel = laws.wrap(psi_odom - path.course, ops)
    e = laws.los_error(y, y_int, g.sigma) if ilos else y
    viol = ca.SX(0.0)
    if constant or stopped:
        mu = ca.SX(0.0)
    else:
        # DeltaIntegrator.choose with StabilitySet.admissible_mu(e, Delta, period)
        low, high, _, _ = laws.admissible_interval(*laws.roots(e, delta, st, ops), delta,
                                                   p['period'], st, ops)
        mu = laws.choose_mu(mu_cmd, low, high, st.delta_bar, clamp, ops)
        inside = ca.logic_and(low - 1e-9 <= mu, mu <= high + 1e-9)
        viol = ca.if_else(inside, 0.0, 1.0)
    ref = laws.ilos_reference_law(g.sigma, ops) if ilos else laws.los_reference_law(ops)
    out = laws.autopilot(nom, g, ref, y, psi_rel, u, v, r, delta, mu, path.course, y_int, ops)
    t_u, t_r = laws.saturate(out[2], out[3], nom.lim_u, nom.lim_r, ops)  # the autopilot's
    if stopped:
        t_u = t_r = ca.SX(0.0)
    pt_u, pt_r = laws.saturate(t_u, t_r, plant.lim_u, plant.lim_r, ops)  # the plant's
    current = (p['cur_n'], p['cur_e'])

    def rhs(xv: Any) -> Any:
        return ca.vertcat(*laws.plant_rhs(plant, ca.vertsplit(xv), pt_u, pt_r, current, ops))

    xs = carry[:6]
    stepper = STEPPERS[integrator]
    for _ in range(n_sub):
        xs = stepper(rhs, xs, p['dt'])
    if constant:
        new_delta = delta
    else:
        new_delta = ca.fmin(ca.fmax(delta + dt_next * mu, st.delta1), st.delta2)
    new_y_int = y_int + dt_next * out[7] if ilos and not stopped else y_int
    out_carry = ca.vertcat(xs, new_delta, mu, new_y_int)
    # OdometryGate's rules on this fix (position, speed, yaw rate) and on the move to the
    # next one (the jump rule, between fixes one control period apart); NaN fails them all
    moved = ca.hypot(xs[0] - x, xs[1] - yn)
    ok = ca.logic_and(ca.logic_and(ca.fabs(x) <= p['gate_position'],
                                   ca.fabs(yn) <= p['gate_position']),
                      ca.logic_and(ca.hypot(u, v) <= p['gate_speed'],
                                   ca.fabs(r) <= p['gate_yaw_rate']))
    ok = ca.logic_and(ok, moved <= p['gate_jump_speed'] * dt_next + p['gate_jump_tol'])
    rec = ca.vertcat(carry[:6], y, delta, mu, t_u, t_r, viol, ca.if_else(ok, 1.0, 0.0), y_int)
    return ca.Function('los_step', [carry, dt_next, mu_cmd, par], [out_carry, rec])


@lru_cache(maxsize=32)
def _sample_function(n_steps: int, n_sub: int, integrator: str, constant: bool,
                     clamp: bool, ilos: bool = False, wire: bool = False,
                     stopped: bool = False) -> ca.Function:
    """``n_steps`` control steps as one function (``mapaccum`` of :func:`_step_function`):
    ``(carry0, dt_next[1 x n], mu_cmd, par) -> (carries[CARRY x n], records[RECORD x n])``."""
    step = _step_function(n_sub, integrator, constant, clamp, ilos, wire, stopped)
    acc = step.mapaccum('los_sample_acc', n_steps)
    carry = ca.MX.sym('carry', len(CARRY))
    dts = ca.MX.sym('dt_next', 1, n_steps)
    mu_cmd = ca.MX.sym('mu_cmd')
    par = ca.MX.sym('par', len(PARAM_NAMES))
    outs = acc(carry, dts, ca.repmat(mu_cmd, 1, n_steps), ca.repmat(par, 1, n_steps))
    name = (f'los_sample_{n_steps}_{n_sub}_{integrator}_'
            f'{int(constant)}{int(clamp)}{int(ilos)}{int(wire)}{int(stopped)}')
    return native(ca.Function(name, [carry, dts, mu_cmd, par], outs))


class SampleStepper:
    """The control steps between two MPC samples as one compiled evaluation.

    Built once per structure (steps per sample, plant steps per control step, integrator,
    constant-Delta mode, per-step clamp); the numbers are inputs. :meth:`run` integrates
    ``n`` steps from ``carry`` with ``mu_cmd`` held.
    """

    def __init__(self, n_sub: int, integrator: str, constant: bool, clamp: bool,
                 par: np.ndarray, ilos: bool = False, wire: bool = False,
                 stopped: bool = False) -> None:
        self._key = (n_sub, integrator, constant, clamp, ilos, wire, stopped)
        self._par = par
        self._bufs: dict[int, _Buffered] = {}

    def set_parameters(self, par: np.ndarray) -> None:
        """New numbers from the next :meth:`run` on (a route's next leg)."""
        self._par = par
        for b in self._bufs.values():
            b.args[3][:] = par

    def _buffer(self, n: int) -> _Buffered:
        b = self._bufs.get(n)
        if b is None:
            b = _Buffered(_sample_function(n, *self._key))
            b.args[3][:] = self._par
            self._bufs[n] = b
        return b

    def run(self, carry: np.ndarray, dt_next: np.ndarray, mu_cmd: float
            ) -> tuple[np.ndarray, np.ndarray]:
        """``(carries (n, len(CARRY)), records (n, len(RECORD)))``: the state after each step (Delta
        advanced to the next instant) and each step's :data:`RECORD`."""
        n = len(dt_next)
        b = self._buffer(n)
        b.args[0][:] = carry
        b.args[1][:] = dt_next
        b.args[2][0] = mu_cmd
        b()
        return b.res[0].reshape(n, len(CARRY)), b.res[1].reshape(n, len(RECORD))


# --- the run -----------------------------------------------------------------------------------
@dataclass
class EngineTimes:
    """Where a compiled run's wall time went (s): the MPC samples (planner, solve, checks),
    the compiled steps between them (with the gate's flags) and the whole run."""

    mpc_s: float = 0.0
    steps_s: float = 0.0
    total_s: float = 0.0


def check_supported(cfg: SimConfig, mpc: LosMpc | None) -> None:
    """Raise ``ValueError`` naming the first option the compiled engine does not run."""
    if cfg.noise.enabled:
        raise ValueError("engine='compiled' does not support odometry noise or a navigation "
                         "timing (sim.noise: position_std, heading_std, u_std, v_std, r_std, "
                         "rate, latency, dropout); use engine='reference'")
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
    if mpc is not None and mpc.backend.name != 'buffered':
        raise ValueError("engine='compiled' needs mpc = a LosMpc on the 'buffered' backend "
                         '(BufferedLosMpc; or None: built and cached by the engine), not one on '
                         f'the {mpc.backend.name!r} backend')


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


def simulate_compiled(cfg: SimConfig, progress: Any = None, mpc: LosMpc | None = None,
                      times: EngineTimes | None = None) -> SimResult:
    """:func:`.simulation.simulate` with ``engine='compiled'`` (see the module docstring);
    ``times``, if given, is filled with where the wall time went.

    One run at a time per solver: the cached solver (``mpc=None``) is shared by the runs of a
    process, so run them one after another (or in separate processes), not on threads.
    """
    check_supported(cfg, mpc)
    wall0 = time.perf_counter()
    nominal, plant_model = vessel_models(cfg)
    use_mpc = cfg.delta_mode == 'mpc'
    anytime: AnytimeMpc | None = None
    planner: Planner | None = None
    stability: StabilitySet | None = None
    route = cfg.route
    if use_mpc:
        if mpc is None:
            mpc = cached_mpc(cfg.vessel, cfg.guidance, cfg.stability, cfg.mpc)
        mpc.reset()
        anytime = AnytimeMpc(mpc)
        planner = Planner(mpc.stability, route if route is not None else cfg.path,
                          cfg.mpc.sample_time, cfg.mpc.horizon, guidance=cfg.guidance)
        stability = mpc.stability
        if not stability.delta_in_bounds(cfg.delta0, 0.0):
            p = stability.params
            raise ParameterError(f'initial Delta = {cfg.delta0} must lie in [Delta1, Delta2] = '
                                 f'[{p.delta1}, {p.delta2}] (11)')
    h = cfg.control_period
    # the reference's objects validate the same inputs: build them for their checks only
    ControllerSettings(period=h, clamp_per_step=cfg.clamp_per_step, mu_timeout=cfg.mu_timeout,
                       odom_timeout=cfg.odom_timeout)
    plant = Plant(plant_model, initial_state(cfg), cfg.dt, cfg.plant_integrator,
                  cfg.current_ned)
    n_sub = plant.steps_in(h)
    tick_ns = timebase.period_ns(1.0 / h)
    n_ticks = int(round(cfg.duration / h))
    per_block = int(round(cfg.mpc.sample_time / h)) if use_mpc else max(1, int(round(1.0 / h)))
    tracker = RouteTracker(route) if route is not None else None
    path = tracker.path if tracker is not None else cfg.path
    stop_at_end = route is not None and route.params.end_of_route == 'stop'

    def parameters() -> np.ndarray:
        return _parameters(replace(cfg, path=path), nominal, plant_model, stability)

    ilos = cfg.guidance.mode == 'ilos'
    structure = (n_sub, cfg.plant_integrator, not use_mpc, cfg.clamp_per_step)
    stepper = SampleStepper(*structure, parameters(), ilos, cfg.wire_frames)
    stopped_stepper: SampleStepper | None = None

    ns = np.arange(n_ticks + 1, dtype=np.int64) * tick_ns
    t_all = (ns // 1_000_000_000).astype(float) + 1e-9 * (ns % 1_000_000_000).astype(float)
    dt_next = np.diff(t_all)  # GuidanceController.advance: now - t_last

    rec = np.empty((n_ticks + 1, 12))
    rec[:, 0] = t_all
    route_rec = np.zeros((n_ticks + 1, 2))
    switch_t: list[float] = []
    route_end_t = math.nan
    log = SampleLog()
    viol_steps = 0
    carry = np.concatenate([plant.state, [cfg.delta0, 0.0, 0.0]])
    i_y_int = CARRY.index('y_int')
    prev: tuple[np.ndarray, float] | None = None
    t_mpc = t_steps = 0.0
    next_progress = 0.0
    mu_cmd = 0.0
    k = 0
    while k <= n_ticks:
        t = float(t_all[k])
        xv = carry[:6]
        state = (odometry_fields(xv).to_ned() if cfg.wire_frames
                 else NedState(*(float(c) for c in xv)))
        switched = False
        if tracker is not None:
            # GuidanceController.advance: the switching rule at this instant's odometry
            upd = tracker.update(state.x, state.y)
            if upd.just_finished:
                route_end_t = t
            if upd.switched or k == 0:  # a new leg (at k = 0: the route's activation)
                path = tracker.path
                stepper.set_parameters(parameters())
                mu_cmd = 0.0  # until the planner's mu for the new leg
                carry[i_y_int] = 0.0  # the ILOS integral belongs to a leg
                switched = upd.switched
                if switched:
                    switch_t.append(t)
        if use_mpc and k < n_ticks and (k % per_block == 0 or switched):
            assert planner is not None and anytime is not None and mpc is not None
            t0 = time.perf_counter()
            _, y_k = path.errors(state.x, state.y)
            snap = GuidanceSnapshot(t, float(carry[6]), float(carry[7]), y_k,
                                    tracker.leg if tracker is not None else 0, switched,
                                    float(carry[i_y_int]))
            res = log.solve(cfg, planner, anytime, mpc.stability, t, (state, t), snap, switched)
            if not math.isfinite(res.mu):
                raise InputError(f'non-finite mu ({res.mu})')
            mu_cmd = float(res.mu)
            t_mpc += time.perf_counter() - t0
        t0 = time.perf_counter()
        run = stepper
        if stop_at_end and tracker is not None and tracker.finished:
            if stopped_stepper is None:
                stopped_stepper = SampleStepper(*structure, parameters(), ilos,
                                                cfg.wire_frames, stopped=True)
            stopped_stepper.set_parameters(parameters())
            run = stopped_stepper
        n = min(per_block - k % per_block, n_ticks - k) if k < n_ticks else 1
        if n == per_block or k + n == n_ticks or k == n_ticks:
            carries, recs = run.run(carry, dt_next[k:k + n] if k < n_ticks else np.zeros(1),
                                    mu_cmd)
        else:  # the rest of a sample after a leg switch: one step at a time
            parts = []
            c = carry
            for j in range(n):
                cj, rj = run.run(c, dt_next[k + j:k + j + 1], mu_cmd)
                parts.append((cj.copy(), rj.copy()))  # the buffers are reused by the next call
                c = parts[-1][0][-1]
            carries = np.vstack([q[0] for q in parts])
            recs = np.vstack([q[1] for q in parts])
        if tracker is not None and not tracker.finished and n > 1:
            # the first later instant of this block at which the switching rule fires: the
            # block ends there (RouteTracker.remaining, elementwise)
            pc = path.coeffs
            along = (recs[1:, 0] - pc.x0) * pc.cos + (recs[1:, 1] - pc.y0) * pc.sin
            hit = np.flatnonzero(route.lengths[tracker.leg] - along < route.params.switch_distance)
            if hit.size:
                n = int(hit[0]) + 1
                carries, recs = carries[:n], recs[:n]
        if cfg.plausibility is not None and not recs[:, 12].all():
            # a rule may fail at a fix of this block or at the next one: replay them exactly
            last = k + n if k + n <= n_ticks and k < n_ticks else k + n - 1
            fixes = np.vstack([recs[:, :6], carries[-1:, :6]])[:last - k + 1]
            _replay_gate(cfg.plausibility, fixes, t_all[k:last + 1], prev)
        if not np.isfinite(recs[:, :11]).all():
            bad = int(np.argmax(~np.isfinite(recs[:, :11]).all(axis=1)))
            raise InputError(f"engine='compiled': the control law cannot use the state at "
                             f't = {t_all[k + bad]} s ({recs[bad, :6].tolist()}); the reference '
                             "engine zeroes the commands there (use engine='reference')")
        rec[k:k + n, 1:12] = recs[:, :11]
        route_rec[k:k + n, 0] = tracker.leg if tracker is not None else 0
        route_rec[k:k + n, 1] = recs[:, RECORD.index('y_int')]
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
    return SimResult.from_records(cfg, rec, log.samples, log.statuses, log.solve_ms,
                                  (log.violations, viol_steps) if use_mpc else None, wall,
                                  log.results, route_rec, switch_t, log.switch, route_end_t)


__all__ = ['BufferedLosMpc', 'SampleStepper', 'EngineTimes', 'cached_mpc', 'check_supported',
           'simulate_compiled']

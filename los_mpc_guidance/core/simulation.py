"""Deterministic headless closed-loop simulation: plant + autopilot + (MPC or constant Delta).

The paper's settings by default (Section 5): y(0) = 4 m, psi = 0, u = u_d, v = r = 0, 100 s,
Euler with 0.005-s steps for the plant and the control law, MPC at T_s = 1 s with H_p = 13.
Every setting can be overridden; the plant may use other vessel parameters than the autopilot
and the MPC (model mismatch), and an ocean current.

Time is simulated (``t = k dt``); the MPC runs without a wall-clock budget unless one is given,
so a run is reproducible to the bit on one machine.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import ParameterError
from .guidance import Autopilot, GuidanceParams, StraightPath
from .integrators import LIST_STEPPERS, STEPPERS
from .metrics import run_metrics
from .model import VesselModel, VesselParams, plant_rhs
from .mpc import LosMpc, MpcParams, MpcResult, MpcState, MpcStatus
from .stability import DeltaIntegrator, StabilityParams, StabilitySet

Progress = Callable[[float, float], None]


@dataclass(frozen=True)
class SimConfig:
    """One headless run. ``delta_mode``: 'mpc' (Delta from the MPC's mu) or 'constant'."""

    duration: float = 100.0  # s
    dt: float = 0.005  # s, plant and control step
    plant_integrator: str = 'euler'
    delta_mode: str = 'mpc'
    delta0: float = 6.0  # m, Delta(0) (the constant value in 'constant' mode)
    clamp_per_step: bool = True  # False: paper-faithful (mu checked at samples only)
    # initial state, in the path frame: y = cross-track (m), psi_rel = psi - chi_p (rad)
    y0: float = 4.0
    along0: float = 0.0
    psi_rel0: float = 0.0
    u0: float | None = None  # None: u_d
    v0: float = 0.0
    r0: float = 0.0
    path: StraightPath = field(default_factory=StraightPath)
    vessel: VesselParams = field(default_factory=VesselParams)  # the autopilot's and MPC's model
    plant_vessel: VesselParams | None = None  # None: the same as ``vessel``
    current_ned: tuple[float, float] | None = None  # m/s
    guidance: GuidanceParams = field(default_factory=GuidanceParams)
    stability: StabilityParams = field(default_factory=StabilityParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    mpc_budget_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ParameterError(f'sim.duration = {self.duration} must be > 0')
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ParameterError(f'sim.dt = {self.dt} must be > 0')
        if self.delta_mode not in ('mpc', 'constant'):
            raise ParameterError(f"sim.delta_mode = {self.delta_mode!r} must be 'mpc' or 'constant'")
        if self.plant_integrator not in STEPPERS:
            raise ParameterError(
                f'sim.plant_integrator = {self.plant_integrator!r} must be one of {sorted(STEPPERS)}')
        if self.delta_mode == 'mpc':
            n = self.mpc.sample_time / self.dt
            if abs(n - round(n)) > 1e-6:
                raise ParameterError(
                    f'sim.dt = {self.dt} must divide mpc.sample_time = {self.mpc.sample_time}')
        if not (math.isfinite(self.delta0) and self.delta0 > 0.0):
            raise ParameterError(f'sim.delta0 = {self.delta0} must be > 0 (LOS needs Delta > 0)')


@dataclass
class SimResult:
    """Traces of one run (every control step) and of the MPC samples."""

    config: SimConfig
    t: np.ndarray
    x: np.ndarray  # NED north (m)
    y_ned: np.ndarray  # NED east (m)
    psi: np.ndarray  # rad
    u: np.ndarray
    v: np.ndarray
    r: np.ndarray
    cross_track: np.ndarray  # the paper's y (m)
    delta: np.ndarray  # m
    mu: np.ndarray  # applied mu (m/s)
    thrust_u: np.ndarray  # N
    thrust_r: np.ndarray  # N m
    sample_t: np.ndarray  # MPC sample instants (s)
    sample_mu: np.ndarray  # mu the MPC returned at each sample
    sample_lambda1: np.ndarray
    sample_lambda2: np.ndarray
    sample_status: list[str]
    solve_ms: np.ndarray
    violations_at_samples: int | None
    violations_at_steps: int | None
    wall_time_s: float
    mpc_results: list[MpcResult] = field(default_factory=list, repr=False)

    def metrics(self) -> dict[str, object]:
        return run_metrics(self.t, self.cross_track, self.delta, self.violations_at_samples,
                           self.violations_at_steps, self.solve_ms, self.wall_time_s)


def simulate(config: SimConfig | None = None, progress: Progress | None = None,
             mpc: LosMpc | None = None) -> SimResult:
    """Run one closed loop. ``progress(t, duration)`` is called about once per simulated second.

    ``mpc`` may be a solver built before (its build is then not part of the wall time).
    """
    cfg = config if config is not None else SimConfig()
    wall0 = time.perf_counter()
    nominal = VesselModel(cfg.vessel)
    plant = nominal if cfg.plant_vessel is None else VesselModel(cfg.plant_vessel)
    autopilot = Autopilot(nominal, cfg.guidance)
    step = LIST_STEPPERS[cfg.plant_integrator]
    use_mpc = cfg.delta_mode == 'mpc'
    stability: StabilitySet | None = None
    integ: DeltaIntegrator | None = None
    if use_mpc:
        if mpc is None:
            mpc = LosMpc(nominal, cfg.guidance, cfg.stability, cfg.mpc)
        else:
            mpc.reset()
        stability = mpc.stability
        integ = DeltaIntegrator(stability, cfg.delta0, clamp=cfg.clamp_per_step)
    n_steps = int(round(cfg.duration / cfg.dt))
    per_sample = int(round(cfg.mpc.sample_time / cfg.dt)) if use_mpc else 0
    path = cfg.path
    # initial pose from the path-frame start
    c, s = math.cos(path.course), math.sin(path.course)
    x0 = path.x0 + cfg.along0 * c - cfg.y0 * s
    y0 = path.y0 + cfg.along0 * s + cfg.y0 * c
    u0 = cfg.guidance.u_d if cfg.u0 is None else cfg.u0
    state = [float(x0), float(y0), path.course + cfg.psi_rel0, float(u0), cfg.v0, cfg.r0]
    current = cfg.current_ned

    rec = np.empty((n_steps + 1, 12))
    samples: list[tuple[float, float, float, float]] = []
    statuses: list[str] = []
    solve_ms: list[float] = []
    results: list[MpcResult] = []
    viol_samples = 0
    mu_cmd = 0.0
    mu_applied = 0.0
    delta = cfg.delta0
    t_u = t_r = 0.0
    next_progress = 0.0

    for k in range(n_steps + 1):
        t = k * cfg.dt
        _, e = path.errors(state[0], state[1])
        psi_rel = path.relative_heading(state[2])
        if use_mpc:
            assert mpc is not None and integ is not None and stability is not None
            delta = integ.delta
            if k % per_sample == 0 and k < n_steps:
                res = mpc.solve(MpcState(e, psi_rel, state[3], state[4], state[5], delta,
                                         mu_applied), budget_s=cfg.mpc_budget_s)
                mu_cmd = res.mu
                l1, l2 = stability.lambdas(e, delta)
                samples.append((t, mu_cmd, l1, l2))
                statuses.append(res.status.value)
                solve_ms.append(res.solve_time_s * 1e3)
                results.append(res)
                if not stability.check_mu(e, delta, mu_cmd, cfg.mpc.sample_time):
                    viol_samples += 1
            if k < n_steps:
                mu_applied = integ.step(mu_cmd, e, cfg.dt)
        out = autopilot.compute(e, psi_rel, state[3], state[4], state[5], delta,
                                mu_applied if use_mpc else 0.0, path.course)
        t_u, t_r = out.thrust_u, out.thrust_r
        rec[k] = (t, state[0], state[1], state[2], state[3], state[4], state[5], e, delta,
                  mu_applied if use_mpc else 0.0, t_u, t_r)
        if k == n_steps:
            break
        thrust = (t_u, t_r)
        state = step(lambda xv: plant_rhs(plant, xv, thrust, current), state, cfg.dt)
        if progress is not None and t >= next_progress:
            progress(t, cfg.duration)
            next_progress += 1.0
    if progress is not None:
        progress(cfg.duration, cfg.duration)

    smp = np.array(samples) if samples else np.empty((0, 4))
    return SimResult(
        config=cfg, t=rec[:, 0], x=rec[:, 1], y_ned=rec[:, 2], psi=rec[:, 3], u=rec[:, 4],
        v=rec[:, 5], r=rec[:, 6], cross_track=rec[:, 7], delta=rec[:, 8], mu=rec[:, 9],
        thrust_u=rec[:, 10], thrust_r=rec[:, 11], sample_t=smp[:, 0], sample_mu=smp[:, 1],
        sample_lambda1=smp[:, 2], sample_lambda2=smp[:, 3], sample_status=statuses,
        solve_ms=np.array(solve_ms),
        violations_at_samples=viol_samples if use_mpc else None,
        violations_at_steps=integ.violations if integ is not None else None,
        wall_time_s=time.perf_counter() - wall0, mpc_results=results)


def status_counts(result: SimResult) -> dict[str, int]:
    """How many MPC samples ended in each status."""
    return {s.value: result.sample_status.count(s.value) for s in MpcStatus}

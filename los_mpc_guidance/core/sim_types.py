"""The types of a headless run, shared by both engines: :class:`SimConfig`, :class:`SimResult`.

:mod:`.simulation` (the reference loop, and :func:`~.simulation.simulate` for either engine)
and :mod:`.fast_engine` (the compiled loop) both import them from here, so neither engine
imports the other's module at import time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import ParameterError
from .controller import GuidanceSnapshot
from .frames import NedState
from .guidance import GuidanceParams, StraightPath, los_error
from .integrators import STEPPERS
from .metrics import run_metrics
from .model import VesselModel, VesselParams
from .mpc import MpcParams, MpcResult
from .noise import NoiseParams, check_noise_gate
from .planner import AnytimeMpc, Planner
from .plausibility import PlausibilityParams
from .route import Route
from .rules import require_bool
from .stability import StabilityParams, StabilitySet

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
    # initial state, in the path frame (a route's first leg, from its first waypoint):
    # y = cross-track (m), psi_rel = psi - chi_p (rad)
    y0: float = 4.0
    along0: float = 0.0
    psi_rel0: float = 0.0
    u0: float | None = None  # None: u_d
    v0: float = 0.0
    r0: float = 0.0
    path: StraightPath = field(default_factory=StraightPath)
    #: a route of waypoints (NED) to follow instead of ``path`` (None: ``path``)
    route: Route | None = None
    vessel: VesselParams = field(default_factory=VesselParams)  # the autopilot's and MPC's model
    plant_vessel: VesselParams | None = None  # None: the same as ``vessel``
    current_ned: tuple[float, float] | None = None  # m/s
    guidance: GuidanceParams = field(default_factory=GuidanceParams)
    stability: StabilityParams = field(default_factory=StabilityParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    mpc_budget_s: float | None = None
    #: Hz; None: every plant step (1/dt, the paper's). The autopilot's rate in the stack.
    control_rate: float | None = None
    #: pass the odometry through the wire's ENU/FLU fields and back, as the nodes do
    wire_frames: bool = False
    #: initial plant state [x, y, psi, u, v, r] (NED/FRD); None: from y0, along0, psi_rel0, ...
    initial_ned: tuple[float, float, float, float, float, float] | None = None
    mu_timeout: float = 2.5  # s, the autopilot's
    odom_timeout: float = 0.5  # s, the autopilot's
    #: the autopilot's plausibility gate on odometry (None: off); an implausible plant state
    #: raises InputError out of :func:`simulate`
    plausibility: PlausibilityParams | None = field(default_factory=PlausibilityParams)
    #: measurement noise on the odometry the controller and the planner get, and the
    #: navigation's timing (rate, latency, dropouts) on the control grid (the plant's
    #: ``noise.*``, :mod:`.noise`, :mod:`.navigation`; default none). Keyed by the stamp in ns.
    noise: NoiseParams = field(default_factory=NoiseParams)

    @property
    def control_period(self) -> float:
        """The autopilot's period, s."""
        return self.dt if self.control_rate is None else 1.0 / self.control_rate

    @staticmethod
    def stack_twin(**changes: object) -> 'SimConfig':
        """The headless twin of ``scripts/run_stack.sh`` with config/guidance.yaml's values:
        50-Hz control and odometry, commands held between them, the wire's frames. ``changes``
        override fields (e.g. ``initial_ned``, ``path`` from a parameter file: see
        :func:`los_mpc_guidance.tools.twin.twin_config`)."""
        args: dict[str, object] = {'control_rate': 50.0, 'wire_frames': True}
        args.update(changes)
        return SimConfig(**args)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        require_bool('sim.clamp_per_step', self.clamp_per_step)
        require_bool('sim.wire_frames', self.wire_frames)
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ParameterError(f'sim.duration = {self.duration} must be > 0')
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ParameterError(f'sim.dt = {self.dt} must be > 0')
        if self.delta_mode not in ('mpc', 'constant'):
            raise ParameterError(f"sim.delta_mode = {self.delta_mode!r} must be 'mpc' or 'constant'")
        if self.plant_integrator not in STEPPERS:
            raise ParameterError(
                f'sim.plant_integrator = {self.plant_integrator!r} must be one of {sorted(STEPPERS)}')
        if self.control_rate is not None:
            if not (math.isfinite(self.control_rate) and self.control_rate > 0.0):
                raise ParameterError(f'sim.control_rate = {self.control_rate} must be > 0')
            n = self.control_period / self.dt
            if abs(n - round(n)) > 1e-6 or round(n) < 1:
                raise ParameterError(f'sim.dt = {self.dt} must divide the control period '
                                     f'1/control_rate = {self.control_period}')
        if self.delta_mode == 'mpc':
            n = self.mpc.sample_time / self.control_period
            if abs(n - round(n)) > 1e-6:
                raise ParameterError(
                    f'the control period {self.control_period} must divide mpc.sample_time = '
                    f'{self.mpc.sample_time}')
        if not (math.isfinite(self.delta0) and self.delta0 > 0.0):
            raise ParameterError(f'sim.delta0 = {self.delta0} must be > 0 (LOS needs Delta > 0)')
        check_noise_gate(self.noise, self.plausibility)
        if self.noise.timed:
            from .navigation import sample_period_ns
            from .timebase import period_ns
            gap = sample_period_ns(self.noise, period_ns(1.0 / self.control_period)) * 1e-9
            if not self.noise.latency + gap < self.odom_timeout:
                raise ParameterError(
                    f'noise.latency + 1 / noise.rate = {self.noise.latency:g} + {gap:g} s must '
                    f'be < sim.odom_timeout = {self.odom_timeout:g} s: the newest fix is that '
                    'old just before the next one arrives, and the autopilot would give zero '
                    'commands between fixes')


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
    #: the active route leg at every step (0 without a route)
    leg: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int), repr=False)
    #: the ILOS integral state at every step, s (0 in LOS mode)
    y_int: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    #: the instants a new leg became active, s
    switch_t: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    #: per MPC sample: True if it was solved for a leg switch (at the switch instant)
    sample_switch: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool),
                                      repr=False)
    #: when the end of the route was reached, s (NaN: not reached, or no route)
    route_end_t: float = math.nan

    @classmethod
    def from_records(cls, config: SimConfig, rec: np.ndarray, samples: list, statuses: list[str],
                     solve_ms: list[float], violations: tuple[int, int] | None,
                     wall_time_s: float, mpc_results: list[MpcResult],
                     route_rec: np.ndarray | None = None, switch_t: list[float] | None = None,
                     sample_switch: list[bool] | None = None,
                     route_end_t: float = math.nan) -> 'SimResult':
        """The result of either engine from its records: ``rec`` one row per control step
        ``[t, x, y, psi, u, v, r, cross_track, delta, mu, T_u, T_r]``, ``samples`` one
        ``[t, mu, lambda1, lambda2]`` per MPC sample, ``violations`` (at samples, at steps) or
        None without the MPC; ``route_rec`` one ``[leg, y_int]`` per step (None: zeros),
        ``switch_t`` the switch instants, ``sample_switch`` one flag per sample."""
        smp = np.array(samples) if samples else np.empty((0, 4))
        n = len(rec)
        rr = route_rec if route_rec is not None else np.zeros((n, 2))
        return cls(
            config=config, t=rec[:, 0], x=rec[:, 1], y_ned=rec[:, 2], psi=rec[:, 3],
            u=rec[:, 4], v=rec[:, 5], r=rec[:, 6], cross_track=rec[:, 7], delta=rec[:, 8],
            mu=rec[:, 9], thrust_u=rec[:, 10], thrust_r=rec[:, 11], sample_t=smp[:, 0],
            sample_mu=smp[:, 1], sample_lambda1=smp[:, 2], sample_lambda2=smp[:, 3],
            sample_status=statuses, solve_ms=np.array(solve_ms),
            violations_at_samples=violations[0] if violations is not None else None,
            violations_at_steps=violations[1] if violations is not None else None,
            wall_time_s=wall_time_s, mpc_results=mpc_results,
            leg=rr[:, 0].astype(int), y_int=rr[:, 1].copy(),
            switch_t=np.array(switch_t if switch_t is not None else [], dtype=float),
            sample_switch=np.array(sample_switch if sample_switch is not None
                                   else [False] * len(smp), dtype=bool),
            route_end_t=route_end_t)

    def metrics(self) -> dict[str, object]:
        return run_metrics(self.t, self.cross_track, self.delta, self.violations_at_samples,
                           self.violations_at_steps, self.solve_ms, self.wall_time_s)


#: the engines :func:`simulate` runs
ENGINES = ('reference', 'compiled')


def initial_state(cfg: SimConfig) -> list[float]:
    """``[x, y, psi, u, v, r]`` NED/FRD: ``initial_ned``, or the path-frame start."""
    if cfg.initial_ned is not None:
        return [float(c) for c in cfg.initial_ned]
    path = cfg.route.legs[0] if cfg.route is not None else cfg.path
    c, s = math.cos(path.course), math.sin(path.course)
    u0 = cfg.guidance.u_d if cfg.u0 is None else cfg.u0
    return [path.x0 + cfg.along0 * c - cfg.y0 * s, path.y0 + cfg.along0 * s + cfg.y0 * c,
            path.course + cfg.psi_rel0, float(u0), cfg.v0, cfg.r0]


def vessel_models(cfg: SimConfig) -> tuple[VesselModel, VesselModel]:
    """``(nominal, plant)``: the autopilot's and MPC's model, and the plant's (the same object
    unless ``plant_vessel`` is set: model mismatch)."""
    nominal = VesselModel(cfg.vessel)
    return nominal, nominal if cfg.plant_vessel is None else VesselModel(cfg.plant_vessel)


@dataclass
class SampleLog:
    """The MPC samples of a run, recorded the same way by both engines: per sample
    ``[t, mu, lambda1, lambda2]``, its status, solve time (ms), result and whether it was
    solved for a leg switch, and how many mu broke (11)-(12) at their sample."""

    samples: list[tuple[float, float, float, float]] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)
    solve_ms: list[float] = field(default_factory=list)
    results: list[MpcResult] = field(default_factory=list)
    switch: list[bool] = field(default_factory=list)
    violations: int = 0

    def solve(self, cfg: SimConfig, planner: Planner, anytime: AnytimeMpc,
              stability: StabilitySet, t: float, odom: tuple[NedState, float] | None,
              snap: GuidanceSnapshot, switched: bool) -> MpcResult:
        """The planner's request at ``t`` from ``odom`` and ``snap``, solved without a
        deadline unless ``cfg.mpc_budget_s``; recorded, and checked against (11)-(12) at the
        error the LOS law acts on (y; y + sigma y_int in ILOS mode)."""
        req = planner.request(t, odom, snap)
        if isinstance(req, MpcResult):
            res = req
            l1 = l2 = math.nan
        else:
            got = anytime.solve(req, budget_s=cfg.mpc_budget_s)
            assert got is not None  # nothing cuts a headless solve
            res = got
            l1, l2 = req.bounds.lambda1, req.bounds.lambda2
        self.samples.append((t, res.mu, l1, l2))
        self.switch.append(switched)
        self.statuses.append(res.status.value)
        self.solve_ms.append(res.solve_time_s * 1e3)
        self.results.append(res)
        if not stability.check_mu(los_error(snap.cross_track, snap.y_int, cfg.guidance),
                                  snap.delta, res.mu, cfg.mpc.sample_time):
            self.violations += 1
        return res

"""Deterministic headless closed loop: the core's Plant, GuidanceController and anytime MPC.

:func:`simulate` composes exactly the objects the nodes wrap (:class:`~.plant.Plant` for
``vessel_plant``, :class:`~.controller.GuidanceController` for ``autopilot``,
:class:`~.planner.Planner` and :class:`~.planner.AnytimeMpc` for ``mpc_planner``) under a
simulated clock. Per control instant ``t_k`` (as in the stack): odometry of the plant state,
Delta advanced to ``t_k``, at each MPC sample the planner's solve from that odometry and the
guidance snapshot, the commands, then the plant integrates one control period with them held.

The paper's settings by default (Section 5): y(0) = 4 m, psi = 0, u = u_d, v = r = 0, 100 s,
Euler with 0.005-s steps, control at every step (200 Hz), MPC at T_s = 1 s with H_p = 13.
:meth:`SimConfig.stack_twin` is the headless twin of the DDS stack instead: commands held for
the autopilot's period (50 Hz), odometry through the wire's ENU/FLU fields and back, the
stack's times to the nanosecond (:mod:`.timebase`); a lockstep run over DDS equals it.

**Routes** (``SimConfig.route``, :mod:`.route`): the controller follows the route's legs; at a
leg switch (reported by :meth:`~.controller.GuidanceController.advance`) the planner solves at
once, at the switch instant, for the new leg (outside the T_s grid; the grid goes on), and the
mu is tagged with the leg. ``SimResult.leg`` is the active leg at every step,
``switch_t`` the switch instants and ``sample_switch`` marks the solves made for a switch.
**ILOS** is ``guidance.mode: ilos`` (:class:`~.guidance.GuidanceParams`); ``SimResult.y_int``
is its integral state, and the violations at samples and steps are counted at the error the LOS
law acts on, ``e = y + sigma y_int`` (:func:`~.guidance.los_error`; y in LOS mode). Without a route and in LOS mode every existing field is what it was.

Time is simulated; the MPC runs without a wall-clock budget unless one is given, so a run is
reproducible to the bit on one machine.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import ParameterError
from . import timebase
from .controller import ControllerSettings, GuidanceController
from .frames import NedState, odometry_fields
from .guidance import GuidanceParams, StraightPath, los_error
from .integrators import STEPPERS
from .metrics import run_metrics
from .model import VesselModel, VesselParams
from .mpc import LosMpc, MpcParams, MpcResult, MpcStatus
from .plant import Plant
from .planner import AnytimeMpc, Planner
from .plausibility import PlausibilityParams
from .route import Route
from .rules import require_bool
from .stability import StabilityParams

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


def simulate(config: SimConfig | None = None, progress: Progress | None = None,
             mpc: LosMpc | None = None, engine: str = 'reference') -> SimResult:
    """Run one closed loop. ``progress(t, duration)`` is called about once per simulated second.

    ``mpc`` may be a solver built before (its build is then not part of the wall time).

    ``engine``: ``'reference'`` (default) composes the core objects the nodes wrap, one Python
    call per control step (a lockstep DDS run equals it to the bit). ``'compiled'`` runs the
    same loop with the steps between two MPC samples as one compiled CasADi function and the
    MPC through function buffers (:mod:`.fast_engine`): the same result type and fields, equal
    to the reference up to rounding; options it does not run raise ``ValueError``. Its
    ``mpc`` must be a :class:`~.fast_engine.BufferedLosMpc` (None: built once per process and
    cached).
    """
    if engine == 'compiled':
        from .fast_engine import simulate_compiled
        return simulate_compiled(config if config is not None else SimConfig(), progress, mpc)
    if engine != 'reference':
        raise ValueError(f'engine = {engine!r} must be one of {list(ENGINES)}')
    cfg = config if config is not None else SimConfig()
    wall0 = time.perf_counter()
    nominal = VesselModel(cfg.vessel)
    plant_model = nominal if cfg.plant_vessel is None else VesselModel(cfg.plant_vessel)
    use_mpc = cfg.delta_mode == 'mpc'
    anytime: AnytimeMpc | None = None
    planner: Planner | None = None
    if use_mpc:
        if mpc is None:
            mpc = LosMpc(nominal, cfg.guidance, cfg.stability, cfg.mpc)
        else:
            mpc.reset()
        anytime = AnytimeMpc(mpc)
        planner = Planner(mpc.stability, cfg.route if cfg.route is not None else cfg.path,
                          cfg.mpc.sample_time, cfg.mpc.horizon, guidance=cfg.guidance)
    h = cfg.control_period
    ctl = GuidanceController(
        nominal, cfg.guidance, mpc.stability if mpc is not None else None,
        cfg.route if cfg.route is not None else cfg.path, cfg.delta0,
        ControllerSettings(period=h, clamp_per_step=cfg.clamp_per_step,
                           mu_timeout=cfg.mu_timeout, odom_timeout=cfg.odom_timeout),
        cfg.plausibility)
    plant = Plant(plant_model, _initial_state(cfg), cfg.dt, cfg.plant_integrator,
                  cfg.current_ned)
    steps_per_control = plant.steps_in(h)
    tick_ns = timebase.period_ns(1.0 / h)
    n_ticks = int(round(cfg.duration / h))
    per_sample = int(round(cfg.mpc.sample_time / h)) if use_mpc else 0

    rec = np.empty((n_ticks + 1, 12))
    route_rec = np.zeros((n_ticks + 1, 2))
    switch_t: list[float] = []
    sample_switch: list[bool] = []
    route_end_t = math.nan
    samples: list[tuple[float, float, float, float]] = []
    statuses: list[str] = []
    solve_ms: list[float] = []
    results: list[MpcResult] = []
    viol_samples = 0
    next_progress = 0.0
    for k in range(n_ticks + 1):
        t = timebase.ns_seconds(k * tick_ns)
        xv = plant.state
        st = odometry_fields(xv).to_ned() if cfg.wire_frames else NedState(*(float(c) for c in xv))
        ctl.on_odometry(st, t)
        snap = ctl.advance(t)
        # a new leg: a leg switch (not the route's activation at the start)
        switched = snap is not None and snap.switched and (k > 0 or snap.leg > 0)
        if switched:
            switch_t.append(t)
        if snap is not None and math.isnan(route_end_t) and ctl.status.route_finished:
            route_end_t = t
        if use_mpc and k < n_ticks and (k % per_sample == 0 or switched):
            assert planner is not None and anytime is not None and mpc is not None
            req = planner.request(t, ctl.odometry, snap)
            if isinstance(req, MpcResult):
                res = req
                l1 = l2 = math.nan
            else:
                got = anytime.solve(req, budget_s=cfg.mpc_budget_s)
                assert got is not None  # nothing cuts a headless solve
                res = got
                l1, l2 = req.bounds.lambda1, req.bounds.lambda2
            ctl.on_mu(res.mu, t, snap.leg if snap is not None else None)
            samples.append((t, res.mu, l1, l2))
            sample_switch.append(switched)
            statuses.append(res.status.value)
            solve_ms.append(res.solve_time_s * 1e3)
            results.append(res)
            assert snap is not None
            # (11)-(12) at the error the LOS law acts on (y; y + sigma y_int in ILOS mode)
            if not mpc.stability.check_mu(los_error(snap.cross_track, snap.y_int, cfg.guidance),
                                          snap.delta, res.mu, cfg.mpc.sample_time):
                viol_samples += 1
        out = ctl.control(t)
        rec[k] = (t, xv[0], xv[1], xv[2], xv[3], xv[4], xv[5], out.cross_track, out.delta,
                  out.mu_applied, out.thrust_u, out.thrust_r)
        route_rec[k] = (out.leg, out.y_int)
        if k == n_ticks:
            break
        plant.advance_steps(steps_per_control, (out.thrust_u, out.thrust_r))
        if progress is not None and t >= next_progress:
            progress(t, cfg.duration)
            next_progress += 1.0
    if progress is not None:
        progress(cfg.duration, cfg.duration)

    return SimResult.from_records(
        cfg, rec, samples, statuses, solve_ms,
        (viol_samples, ctl.violations_at_steps) if use_mpc else None,
        time.perf_counter() - wall0, results, route_rec, switch_t, sample_switch, route_end_t)


def _initial_state(cfg: SimConfig) -> list[float]:
    """``[x, y, psi, u, v, r]`` NED/FRD: ``initial_ned``, or the path-frame start."""
    if cfg.initial_ned is not None:
        return [float(c) for c in cfg.initial_ned]
    path = cfg.route.legs[0] if cfg.route is not None else cfg.path
    c, s = math.cos(path.course), math.sin(path.course)
    u0 = cfg.guidance.u_d if cfg.u0 is None else cfg.u0
    return [path.x0 + cfg.along0 * c - cfg.y0 * s, path.y0 + cfg.along0 * s + cfg.y0 * c,
            path.course + cfg.psi_rel0, float(u0), cfg.v0, cfg.r0]


def status_counts(result: SimResult) -> dict[str, int]:
    """How many MPC samples ended in each status."""
    return {s.value: result.sample_status.count(s.value) for s in MpcStatus}

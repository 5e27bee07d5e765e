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

**Navigation** (``SimConfig.noise``, :mod:`.navigation`): the odometry's noise, its own sample
rate, latency and dropouts on the control grid; the controller holds the newest fix between
deliveries. Without them every control instant gets the plant state itself, stamped t.

Time is simulated; the MPC runs without a wall-clock budget unless one is given, so a run is
reproducible to the bit on one machine.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import timebase
from .controller import ControllerSettings, GuidanceController
from .frames import NedState, odometry_fields
from .mpc import LosMpc, MpcStatus
from .navigation import Navigation
from .plant import Plant
from .planner import AnytimeMpc, Planner
from .sim_types import (ENGINES, Progress, SampleLog, SimConfig, SimResult, initial_state,
                        vessel_models)

# the shared types live in .sim_types; they are importable from here as before
__all__ = ['ENGINES', 'Progress', 'SimConfig', 'SimResult', 'simulate', 'status_counts',
           'initial_state']


def simulate(config: SimConfig | None = None, progress: Progress | None = None,
             mpc: LosMpc | None = None, engine: str = 'reference') -> SimResult:
    """Run one closed loop. ``progress(t, duration)`` is called about once per simulated second.

    ``mpc`` may be a solver built before (its build is then not part of the wall time).

    ``engine``: ``'reference'`` (default) composes the core objects the nodes wrap, one Python
    call per control step (a lockstep DDS run equals it to the bit). ``'compiled'`` runs the
    same loop with the steps between two MPC samples as one compiled CasADi function and the
    MPC through function buffers (:mod:`.fast_engine`): the same result type and fields, equal
    to the reference up to rounding; options it does not run raise ``ValueError``. Its
    ``mpc`` must be a :class:`~.mpc.LosMpc` on the ``'buffered'`` backend
    (:func:`~.fast_engine.BufferedLosMpc`; None: built once per process and cached).
    """
    if engine == 'compiled':
        from .fast_engine import simulate_compiled
        return simulate_compiled(config if config is not None else SimConfig(), progress, mpc)
    if engine != 'reference':
        raise ValueError(f'engine = {engine!r} must be one of {list(ENGINES)}')
    cfg = config if config is not None else SimConfig()
    wall0 = time.perf_counter()
    nominal, plant_model = vessel_models(cfg)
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
    plant = Plant(plant_model, initial_state(cfg), cfg.dt, cfg.plant_integrator,
                  cfg.current_ned)
    steps_per_control = plant.steps_in(h)
    tick_ns = timebase.period_ns(1.0 / h)
    nav = Navigation(cfg.noise, tick_ns)
    n_ticks = int(round(cfg.duration / h))
    per_sample = int(round(cfg.mpc.sample_time / h)) if use_mpc else 0

    rec = np.empty((n_ticks + 1, 12))
    route_rec = np.zeros((n_ticks + 1, 2))
    switch_t: list[float] = []
    route_end_t = math.nan
    log = SampleLog()
    next_progress = 0.0
    for k in range(n_ticks + 1):
        t = timebase.ns_seconds(k * tick_ns)
        xv = plant.state
        # the fixes delivered now (the state itself, stamped t, without noise or timing)
        for stamp_ns, meas in nav.step(k * tick_ns, xv):
            st = (odometry_fields(meas).to_ned() if cfg.wire_frames
                  else NedState(*(float(c) for c in meas)))
            ctl.on_odometry(st, timebase.ns_seconds(stamp_ns))
        snap = ctl.advance(t)
        # a new leg: a leg switch (not the route's activation at the start)
        switched = snap is not None and snap.switched and (k > 0 or snap.leg > 0)
        if switched:
            switch_t.append(t)
        if snap is not None and math.isnan(route_end_t) and ctl.status.route_finished:
            route_end_t = t
        if use_mpc and k < n_ticks and (k % per_sample == 0 or switched):
            assert planner is not None and anytime is not None and mpc is not None
            assert snap is not None
            res = log.solve(cfg, planner, anytime, mpc.stability, t, ctl.odometry, snap,
                            switched)
            ctl.on_mu(res.mu, t, snap.leg)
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
        cfg, rec, log.samples, log.statuses, log.solve_ms,
        (log.violations, ctl.violations_at_steps) if use_mpc else None,
        time.perf_counter() - wall0, log.results, route_rec, switch_t, log.switch, route_end_t)


def status_counts(result: SimResult) -> dict[str, int]:
    """How many MPC samples ended in each status."""
    return {s.value: result.sample_status.count(s.value) for s in MpcStatus}

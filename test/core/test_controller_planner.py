"""The per-step logic of the nodes, as deterministic core tests: the guidance controller's input
freshness, clock jumps and hard Delta box; the planner's stale inputs; the anytime MPC's
deadline (cut), final gate and recovery from a solver that raises."""

from __future__ import annotations

import math

import pytest

from los_mpc_guidance.core.controller import ControllerSettings, GuidanceController
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import GuidanceParams, StraightPath
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.mpc import LosMpc, MpcStatus
from los_mpc_guidance.core.planner import AnytimeMpc, Planner, PlanRequest
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.errors import InputError

MODEL = VesselModel()
GUIDANCE = GuidanceParams()
SSET = StabilitySet(MODEL, GUIDANCE.u_d, StabilityParams())
PATH = StraightPath()
#: 4 m to starboard of the path along north, heading along it, at u_d
STATE = NedState(x=0.0, y=4.0, psi=0.0, u=0.2, v=0.0, r=0.0)


def controller(**settings: object) -> GuidanceController:
    return GuidanceController(MODEL, GUIDANCE, SSET, PATH, 6.0, ControllerSettings(**settings))


def test_stale_odometry_gives_zero_commands_and_holds_delta() -> None:
    ctl = controller(odom_timeout=0.5, period=0.02)
    ctl.on_odometry(STATE, 0.0)
    ctl.on_mu(-1.0, 0.0)
    out = ctl.step(0.0)
    assert out is not None and out.commanded and out.thrust_r != 0.0
    assert out.mu_applied < 0.0
    d1 = ctl.step(0.02).delta  # type: ignore[union-attr]
    assert d1 < 6.0  # the mu applied over (0, 0.02)
    out = ctl.step(0.6)  # the odometry of t = 0 is 0.6 s old now
    assert out is not None and not out.commanded and (out.thrust_u, out.thrust_r) == (0.0, 0.0)
    assert ctl.status.odom_timeouts == 1 and ctl.status.odom_stale
    held = ctl.delta
    ctl.step(0.62)
    assert ctl.delta == held  # Delta held without odometry


def test_stale_mu_is_replaced_by_zero_after_mu_timeout() -> None:
    ctl = controller(mu_timeout=1.0)
    ctl.on_mu(-0.5, 0.0)
    for k in range(80):
        t = k * 0.02
        ctl.on_odometry(STATE, t)
        out = ctl.step(t)
        assert out is not None
    assert ctl.status.mu_timeouts == 1 and ctl.status.mu_stale
    assert out.mu_applied == 0.0 and out.mu_commanded == 0.0
    with pytest.raises(InputError, match='non-finite mu'):
        ctl.on_mu(math.nan, 1.6)
    assert ctl.status.mu_dropped == 1


def test_clock_jump_forgets_inputs_keeps_delta() -> None:
    ctl = controller()
    ctl.on_mu(-0.5, 10.0)
    for k in range(5):
        t = 10.0 + k * 0.02
        ctl.on_odometry(STATE, t)
        ctl.step(t)
    delta = ctl.delta
    assert ctl.step(0.0) is None  # the clock went back: nothing this step
    assert ctl.status.clock_jumps == 1 and ctl.odometry is None
    out = ctl.step(0.02)
    assert out is not None and not out.commanded  # the old time base's odometry is gone
    assert ctl.delta == delta


def test_lockstep_mu_due_at_planner_instants_only() -> None:
    ctl = controller(mu_period=1.0)
    assert ctl.mu_due(0.0) and ctl.mu_due(3.0) and not ctl.mu_due(3.02)
    ctl.on_mu(0.1, 3.0)
    assert not ctl.mu_due(3.0) and ctl.mu_due(4.0)
    assert not controller().mu_due(3.0)  # free-running: never waits


def test_paper_faithful_delta_still_kept_in_its_box() -> None:
    ctl = controller(clamp_per_step=False, period=0.02)
    ctl.on_mu(-10.0, 0.0)  # far below what (11) allows near Delta1
    for k in range(100):
        t = k * 0.02
        ctl.on_odometry(STATE, t)
        ctl.step(t)
        assert SSET.params.delta1 <= ctl.delta <= SSET.params.delta2
    assert ctl.status.delta_clamped >= 1


def test_planner_falls_back_without_fresh_inputs() -> None:
    pl = Planner(SSET, PATH, 1.0, 13)
    res = pl.request(5.0, (STATE, 3.0), None)
    assert not isinstance(res, PlanRequest) and res.status is MpcStatus.FALLBACK_ZERO
    assert res.message == 'no fresh odometry'
    ctl = controller()
    ctl.on_odometry(STATE, 5.0)
    snap = ctl.advance(5.0)
    old = pl.request(7.0, (STATE, 7.0), snap)
    assert not isinstance(old, PlanRequest) and 'guidance state' in old.message
    req = pl.request(5.0, (STATE, 5.0), snap)
    assert isinstance(req, PlanRequest) and req.state.cross_track == 4.0
    assert req.bounds.low < 0.0 < req.bounds.high


def _request() -> PlanRequest:
    ctl = controller()
    ctl.on_odometry(STATE, 0.0)
    req = Planner(SSET, PATH, 1.0, 13).request(0.0, (STATE, 0.0), ctl.advance(0.0))
    assert isinstance(req, PlanRequest)
    return req


def test_cut_returns_the_incumbent_and_the_solve_then_returns_none() -> None:
    anytime = AnytimeMpc(LosMpc(MODEL, GUIDANCE, StabilityParams()))
    req = _request()
    cut: list[object] = []

    def deadline_during_iteration(k: int) -> None:
        if k == 1:  # the deadline fires while the solver is between iterations 1 and 2
            cut.append(anytime.cut(req, 0.5))
    res = anytime.solve(req, iteration_hook=deadline_during_iteration)
    assert res is None  # the deadline owned this tick's result
    got = cut[0]
    assert got.status is MpcStatus.BEST_FEASIBLE and got.deadline_hit  # type: ignore[attr-defined]
    assert req.bounds.contains(got.mu)  # type: ignore[attr-defined]
    assert anytime.cut(req, 0.6) is None  # once only


def test_cut_before_any_iteration_is_zero() -> None:
    anytime = AnytimeMpc(LosMpc(MODEL, GUIDANCE, StabilityParams()))
    req = _request()
    anytime.begin(req)  # a solve handed over (the node: queued for its worker), not started yet
    res = anytime.cut(req, 0.5)
    assert res is not None and res.status is MpcStatus.FALLBACK_ZERO and res.mu == 0.0


def test_deadline_before_the_worker_starts_the_solve_still_owns_the_tick() -> None:
    """The node hands each tick's request to a worker thread; on a loaded machine the deadline
    can come before that thread has started the solve. The deadline must still publish (zero:
    no iterate yet), and the solve, when it starts, must not run and publish late."""
    anytime = AnytimeMpc(LosMpc(MODEL, GUIDANCE, StabilityParams()))
    anytime.solve(_request())  # an earlier tick, solved to the end
    req = _request()
    anytime.begin(req)
    got = anytime.cut(req, 0.5)
    assert got is not None and got.deadline_hit and got.status is MpcStatus.FALLBACK_ZERO
    assert 'deadline' in got.message and got.mu == 0.0
    iterations: list[int] = []
    assert anytime.solve(req, iteration_hook=iterations.append) is None
    assert iterations == []  # it did not iterate: the tick was already answered
    assert anytime.cut(req, 0.6) is None  # once only
    nxt = _request()  # the next tick solves normally
    anytime.begin(nxt)
    res = anytime.solve(nxt)
    assert res is not None and res.status is MpcStatus.OPTIMAL and anytime.cut(nxt, 0.1) is None


def test_solver_exception_falls_back_and_the_next_tick_solves() -> None:
    anytime = AnytimeMpc(LosMpc(MODEL, GUIDANCE, StabilityParams()))
    req = _request()

    def boom(k: int) -> None:
        raise RuntimeError('qpOASES: LBA = -nan')
    res = anytime.solve(req, iteration_hook=boom)
    assert res is not None and res.status is MpcStatus.FALLBACK_ZERO and res.mu == 0.0
    assert 'RuntimeError' in res.error and anytime.solver_errors == 1
    res = anytime.solve(req)
    assert res is not None and res.status is MpcStatus.OPTIMAL and res.mu < 0.0


def test_a_mu_failing_the_final_gate_is_replaced_by_zero() -> None:
    anytime = AnytimeMpc(LosMpc(MODEL, GUIDANCE, StabilityParams()))
    req = _request()
    res = anytime.solve(req)
    assert res is not None
    import dataclasses
    bad = dataclasses.replace(res, mu=req.bounds.high + 1.0)
    out = anytime._checked(req, bad)  # noqa: SLF001 - the gate on its own
    assert out.rejected and out.mu == 0.0 and out.status is MpcStatus.FALLBACK_ZERO


def test_step_gate_waits_for_commands_and_the_planner_tick_by_stamp() -> None:
    from los_mpc_guidance.contract import Ready
    from los_mpc_guidance.core.lockstep import StepGate, barrier_missing
    gate = StepGate(mu_period=1.0)
    gate.begin(3.0, wall_now=100.0)  # a planner instant: commands and mu awaited
    assert gate.missing() == 'commands' and not gate.complete
    assert not gate.on_commands(2.98, 1.0, 2.0)  # an older step's answer does not count
    assert not gate.on_mu(2.0)
    assert gate.on_commands(3.0, 1.0, 2.0) and gate.missing() == 'mu'
    assert gate.waited(101.5) == 1.5
    assert gate.on_mu(3.0) and gate.complete and gate.close() == (1.0, 2.0)
    gate.begin(3.02, 102.0)  # not a planner instant: commands only
    assert gate.on_commands(3.02, float('nan'), 0.0) and gate.complete
    assert gate.close() == (0.0, 0.0) and gate.dropped == 1
    ready = {'autopilot': Ready('autopilot', True),
             'mcap_recorder': Ready('mcap_recorder', True, ('autopilot',))}
    assert barrier_missing(ready, ['autopilot', 'mpc_planner', 'mcap_recorder'],
                           'vessel_plant') == ['mcap_recorder (matched autopilot)', 'mpc_planner']
    ready['mpc_planner'] = Ready('mpc_planner', True)
    ready['mcap_recorder'] = Ready('mcap_recorder', True,
                                   ('autopilot', 'mpc_planner', 'vessel_plant'))
    assert barrier_missing(ready, ['autopilot', 'mpc_planner', 'mcap_recorder'],
                           'vessel_plant') == []

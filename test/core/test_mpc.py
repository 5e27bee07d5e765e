"""The anytime MPC (18)-(23): feasibility, statuses, deadline, warm start, backends."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from paper_bounds import (assert_admissible_by_the_paper, assert_solved_not_worse_than_zero,
                          zero_sequence_cost)

from los_mpc_guidance.core.guidance import GuidanceParams
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.mpc import LosMpc, MpcParams, MpcState, MpcStatus
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.errors import ParameterError

START = MpcState(cross_track=4.0, psi_rel=0.0, u=0.2, v=0.0, r=0.0, delta=6.0)


@pytest.fixture(scope='module')
def model() -> VesselModel:
    return VesselModel()


@pytest.fixture
def mpc(model: VesselModel) -> LosMpc:
    return LosMpc(model, GuidanceParams(), StabilityParams(), MpcParams())


def assert_feasible(result, state: MpcState, mpc: LosMpc) -> None:  # type: ignore[no-untyped-def]
    # (11)-(12) written out from the paper on their own (not the MPC's own gate, check_mu)
    assert_admissible_by_the_paper(mpc, state, result.mu)
    st = mpc.stability
    d = result.predicted_delta
    assert np.all(d >= st.params.delta1 - 1e-9) and np.all(d <= st.params.delta2 + 1e-9)
    if result.status is not MpcStatus.FALLBACK_ZERO:
        for j in range(len(result.mu_sequence)):
            iv = st.admissible_mu(result.predicted_y[j], d[j])
            assert iv.contains(result.mu_sequence[j], tol=1e-9), j


def test_first_solve_from_the_paper_start(mpc: LosMpc) -> None:
    r = mpc.solve(START)
    assert r.status is MpcStatus.OPTIMAL
    assert_feasible(r, START, mpc)
    # far from the path the MPC shortens Delta as fast as (12) allows: mu = alpha lambda1
    l1, _ = mpc.stability.lambdas(4.0, 6.0)
    assert r.mu == pytest.approx(mpc.stability.params.alpha * l1, rel=1e-5)
    assert r.predicted_delta[2] == pytest.approx(3.2, abs=1e-6)
    assert r.cost is not None and r.cost > 0.0 and r.iterations >= 1


def test_random_states_always_give_admissible_mu(mpc: LosMpc) -> None:
    rng = np.random.default_rng(11)
    moved = 0
    for _ in range(40):
        st = MpcState(rng.uniform(-60, 60), rng.uniform(-3.0, 3.0), rng.uniform(0.0, 0.5),
                      rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3), rng.uniform(3.2, 10.0),
                      rng.uniform(-0.05, 0.05))
        r = mpc.solve(st)  # warm-started from the previous state's solution
        assert math.isfinite(r.mu)
        assert_feasible(r, st, mpc)
        # from no warm start: solved and no worse than mu = 0 over the horizon (feasible)
        cost0 = zero_sequence_cost(mpc, st)
        cold = mpc.solve(st)
        assert_feasible(cold, st, mpc)
        assert_solved_not_worse_than_zero(mpc, st, cold, cost0)
        moved += cold.mu != 0.0 and cold.cost < cost0
    # the MPC chose (these seeded states are far from the path's equilibrium: y up to 60 m)
    assert moved >= 30, f'only {moved} of 40 solves improved on mu = 0'


def test_deadline_returns_best_feasible_or_zero(mpc: LosMpc) -> None:
    """A clock that jumps 0.6 s per reading: the 1-s budget runs out after the first
    iteration, so the result is the best feasible iterate so far (or zero)."""
    mpc.solve(START)  # a warm start for the next sample
    ticks = itertools.count()
    clock = lambda: 0.6 * next(ticks)  # noqa: E731
    nxt = MpcState(3.95, 0.0, 0.2, 0.0, 0.0, 4.87, -1.128)
    r = mpc.solve(nxt, budget_s=1.0, clock=clock)
    assert r.deadline_hit and r.iterations == 1
    assert r.status in (MpcStatus.BEST_FEASIBLE, MpcStatus.FALLBACK_ZERO)
    assert_feasible(r, nxt, mpc)
    assert mpc.incumbent is not None and mpc.incumbent[0] == pytest.approx(r.mu)


def test_injected_slowness_stops_at_the_budget(mpc: LosMpc) -> None:
    import time
    calls: list[int] = []

    def slow(k: int) -> None:
        calls.append(k)
        time.sleep(0.05)

    r = mpc.solve(START, budget_s=0.02, iteration_hook=slow)
    assert r.deadline_hit and len(calls) == 1 and r.iterations == 0
    # no solver iteration finished, but the evaluated start point (mu = 0 here) is feasible
    assert r.status in (MpcStatus.BEST_FEASIBLE, MpcStatus.FALLBACK_ZERO)
    assert r.mu == 0.0
    assert r.solve_time_s < 1.0


def test_a_candidate_failing_the_independent_check_is_never_returned(
        mpc: LosMpc, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(StabilitySet, 'check_mu', lambda self, *a, **k: False)
    r = mpc.solve(START)
    assert r.status is MpcStatus.FALLBACK_ZERO and r.mu == 0.0


def test_delta_exactly_on_delta1_is_solved_not_dropped(mpc: LosMpc) -> None:
    """The per-step clamp leaves Delta exactly on Delta1; the solver's own bounds are tighter
    by constraint_margin, which must not turn every solve into the zero fallback."""
    for y in (3.0, 0.5, -2.0):
        st = MpcState(y, 0.0, 0.2, 0.0, 0.0, mpc.stability.params.delta1)
        r = mpc.solve(st)
        assert r.status is MpcStatus.OPTIMAL, r.message
        assert_feasible(r, st, mpc)


def test_bad_state_falls_back_to_zero(mpc: LosMpc) -> None:
    r = mpc.solve(MpcState(float('nan'), 0.0, 0.2, 0.0, 0.0, 6.0))
    assert r.status is MpcStatus.FALLBACK_ZERO and r.mu == 0.0
    r = mpc.solve(MpcState(1.0, 0.0, 0.2, 0.0, 0.0, 2.0))  # Delta outside [Delta1, Delta2]
    assert r.status is MpcStatus.FALLBACK_ZERO and 'Delta' in r.message


def test_backends_and_discretisations_agree(model: VesselModel) -> None:
    results = {}
    for name, prm in [('default', MpcParams()), ('osqp', MpcParams(qp_solver='osqp')),
                      ('rk4', MpcParams(integrator='rk4', substep=0.2)),
                      ('paper', MpcParams.paper())]:
        solver = LosMpc(model, GuidanceParams(), StabilityParams(), prm)
        st = MpcState(2.0, 0.05, 0.2, 0.01, 0.0, 4.0)
        results[name] = solver.solve(st)
        assert_feasible(results[name], st, solver)
    for name in ('osqp', 'rk4', 'paper'):
        assert results[name].mu == pytest.approx(results['default'].mu, abs=2e-3), name
        assert results[name].predicted_y == pytest.approx(results['default'].predicted_y, abs=2e-2)


@pytest.mark.parametrize('changes, match', [
    ({'horizon': 0}, r'mpc\.horizon = 0 must be an integer >= 1'),
    ({'substep': 0.3}, r'mpc\.substep = 0\.3 must divide mpc\.sample_time'),
    ({'integrator': 'midpoint'}, r'mpc\.integrator'),
    ({'k_y': -1.0}, r'mpc\.k_y = -1\.0 must be a finite number > 0'),
    ({'qp_solver': 'gurobi'}, r'mpc\.qp_solver'),
])
def test_bad_mpc_parameters_are_named(changes: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        MpcParams(**changes)  # type: ignore[arg-type]

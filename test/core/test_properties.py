"""Property-based tests (hypothesis): over random states and parameters the MPC's mu is always
admissible and the autopilot's outputs are always finite."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from paper_bounds import (assert_admissible_by_the_paper, assert_solved_not_worse_than_zero,
                          zero_sequence_cost)

from los_mpc_guidance.core.guidance import Autopilot, GuidanceParams
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.mpc import LosMpc, MpcParams, MpcState, MpcStatus
from los_mpc_guidance.core.stability import StabilityParams

MODEL = VesselModel()
finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def stability_params(draw: st.DrawFn, u_d: float) -> StabilityParams:
    delta_min = 2.0 * MODEL.X_d(u_d) / MODEL.Y_d(u_d)  # Theorem 1: Delta1 > 2 X_d / Y_d
    d1 = draw(st.floats(delta_min + 0.01, delta_min + 3.0, **finite))
    return StabilityParams(delta1=d1, delta2=d1 + draw(st.floats(0.5, 10.0, **finite)),
                           delta_bar=draw(st.floats(0.05, 10.0, **finite)),
                           alpha=draw(st.floats(0.05, 0.9999, **finite)))


@st.composite
def states(draw: st.DrawFn, sp: StabilityParams) -> MpcState:
    return MpcState(cross_track=draw(st.floats(-300.0, 300.0, **finite)),
                    psi_rel=draw(st.floats(-math.pi, math.pi, **finite)),
                    u=draw(st.floats(0.0, 1.0, **finite)), v=draw(st.floats(-0.5, 0.5, **finite)),
                    r=draw(st.floats(-0.5, 0.5, **finite)),
                    delta=draw(st.floats(sp.delta1, sp.delta2, **finite)),
                    mu_prev=draw(st.floats(-1.0, 1.0, **finite)))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mpc_mu_is_always_admissible(data: st.DataObject) -> None:
    gp = GuidanceParams(u_d=data.draw(st.floats(0.1, 0.4, **finite)))
    sp = data.draw(stability_params(gp.u_d))
    mpc = LosMpc(MODEL, gp, sp, MpcParams(max_iter=8))
    for _ in range(3):
        s = data.draw(states(sp))
        # warm-started from the previous state's solution: admissible by the paper's (11)-(12),
        # written out on their own (paper_bounds), not by the gate the MPC itself applies
        r = mpc.solve(s)
        assert_admissible_by_the_paper(mpc, s, r.mu)
        if r.status is MpcStatus.FALLBACK_ZERO:
            assert r.mu == 0.0
        # from no warm start: solved (mu = 0 over the horizon is feasible, so the zero
        # fallback would be a failure here), and no worse than that zero sequence
        cost0 = zero_sequence_cost(mpc, s)
        cold = mpc.solve(s)
        assert_admissible_by_the_paper(mpc, s, cold.mu)
        assert_solved_not_worse_than_zero(mpc, s, cold, cost0)


@settings(max_examples=300, deadline=None)
@given(y=st.floats(-1e4, 1e4, **finite), psi=st.floats(-10.0, 10.0, **finite),
       u=st.floats(-1.0, 3.0, **finite), v=st.floats(-2.0, 2.0, **finite),
       r=st.floats(-2.0, 2.0, **finite), delta=st.floats(0.1, 100.0, **finite),
       mu=st.floats(-10.0, 10.0, **finite), course=st.floats(-4.0, 4.0, **finite))
def test_autopilot_outputs_are_always_finite(y: float, psi: float, u: float, v: float, r: float,
                                             delta: float, mu: float, course: float) -> None:
    out = Autopilot(MODEL, GuidanceParams()).compute(y, psi, u, v, r, delta, mu, course)
    assert all(math.isfinite(x) for x in out)
    assert -math.pi <= out.heading_error < math.pi

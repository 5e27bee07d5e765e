"""Theorem 1's admissible mu written out from the paper for the tests, on its own: (7)-(8) and
(11)-(12) in numpy, sharing no code with ``core.stability`` (the gate every mu passes) nor with
the MPC's CasADi constraints, and the cost of the MPC's zero sequence (mu = 0 over the horizon,
always feasible), so that a test can tell a solved mu from the fallback."""

from __future__ import annotations

import math

import numpy as np

from los_mpc_guidance.core.mpc import LosMpc, MpcResult, MpcState, MpcStatus


def paper_interval(mpc: LosMpc, y: float, delta: float) -> tuple[float, float]:
    """``(alpha lambda1, alpha lambda2)`` at (y, Delta): the roots of q (7) with kappa (8),
    from the MPC's X_d = -X(u_d), Y_d = -Y(u_d) and alpha."""
    st = mpc.stability
    xd, yd, ud = st.x_d, st.y_d, st.u_d
    p2 = delta * delta + y * y
    p = math.sqrt(p2)
    k = delta * delta * (2.0 * delta * yd - 3.0 * xd) / (xd * xd * ud)  # (8)
    kp = 6.0 * delta * (delta * yd - xd) / (xd * xd * ud)  # d kappa / d Delta
    a0 = 4.0 * ud * k * (p * yd - xd * delta * delta / p2)
    a1 = -2.0 * ud * p * kp
    a2 = delta - k * xd * ud * delta / p2
    a3 = -k * xd / p
    # q(l) = a0 + a1 l - (a2 + a3 l)^2 = -a3^2 l^2 + (a1 - 2 a2 a3) l + (a0 - a2^2)
    l1, l2 = sorted(float(r.real) for r in np.roots([-a3 * a3, a1 - 2.0 * a2 * a3,
                                                     a0 - a2 * a2]))
    alpha = st.params.alpha
    return alpha * l1, alpha * l2


def assert_admissible_by_the_paper(mpc: LosMpc, state: MpcState, mu: float) -> None:
    """mu held for one sample from ``state`` satisfies (12) (``alpha lambda1 <= mu <= alpha
    lambda2``, ``|mu| <= Delta_bar``) and keeps Delta in [Delta1, Delta2] (11)."""
    p, ts = mpc.stability.params, mpc.params.sample_time
    low, high = paper_interval(mpc, state.cross_track, state.delta)
    tol = 1e-7 * (1.0 + abs(low) + abs(high))
    assert math.isfinite(mu), mu
    assert low - tol <= mu <= high + tol, f'mu = {mu} outside (12) [{low}, {high}] at {state}'
    assert abs(mu) <= p.delta_bar + 1e-9, f'|mu| = {abs(mu)} > Delta_bar = {p.delta_bar}'
    assert p.delta1 - 1e-7 <= state.delta + ts * mu <= p.delta2 + 1e-7, \
        f'Delta + T_s mu = {state.delta + ts * mu} leaves [{p.delta1}, {p.delta2}] (11)'


def zero_sequence_cost(mpc: LosMpc, state: MpcState) -> float:
    """The cost (23) of mu = 0 over the horizon from ``state`` (a solve stopped before its first
    iteration, from no warm start, returns its starting point, the zero sequence). Forgets the
    MPC's warm start."""
    mpc.reset()
    r = mpc.solve(state, should_stop=lambda: True)
    assert r.status is MpcStatus.BEST_FEASIBLE and r.iterations == 0, r
    assert np.all(r.mu_sequence == 0.0) and r.cost is not None
    mpc.reset()
    return r.cost


def assert_solved_not_worse_than_zero(mpc: LosMpc, state: MpcState, r: MpcResult,
                                      cost0: float) -> None:
    """A solve without a deadline from no warm start: a solved status (the zero sequence is
    feasible, so 'fallback_zero' would be a failure), mu the first element of the sequence it
    reports, and a cost (23) no higher than the zero sequence's."""
    assert r.status in (MpcStatus.OPTIMAL, MpcStatus.BEST_FEASIBLE), (state, r)
    assert r.mu == r.mu_sequence[0], (r.mu, r.mu_sequence[:3])
    assert r.cost is not None and r.cost <= cost0 * (1.0 + 1e-12), (r.cost, cost0, state)

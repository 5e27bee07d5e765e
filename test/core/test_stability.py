"""Stability set (Lemma 1, Lemma 2, Theorem 1): q, its roots, dV/dt < 0, parameter rules."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from los_mpc_guidance.core.model import VesselModel, VesselParams
from los_mpc_guidance.core.stability import (DeltaIntegrator, StabilityParams, StabilitySet,
                                             kappa, kappa_prime, lambda_roots, q_value)
from los_mpc_guidance.errors import ParameterError

U_D = 0.2


@pytest.fixture(scope='module')
def st() -> StabilitySet:
    return StabilitySet(VesselModel(), U_D, StabilityParams())


def grid() -> list[tuple[float, float]]:
    return [(y, d) for y in (-100.0, -12.0, -4.0, -0.5, 0.0, 0.3, 2.0, 4.0, 25.0, 100.0)
            for d in (3.1, 3.2, 4.0, 6.0, 8.5, 10.0, 20.0)]


def test_roots_are_roots_and_q_is_positive_between(st: StabilitySet) -> None:
    for y, d in grid():
        l1, l2 = st.lambdas(y, d)
        assert l1 < 0.0 < l2
        scale = abs(q_value(0.0, y, d, st.x_d, st.y_d, U_D))
        for lam in (l1, l2):
            assert abs(q_value(lam, y, d, st.x_d, st.y_d, U_D)) <= 1e-9 * scale
        for f in (0.01, 0.3, 0.5, 0.7, 0.99):
            assert q_value(l1 + f * (l2 - l1), y, d, st.x_d, st.y_d, U_D) > 0.0
        assert q_value(l2 + 0.01 * (l2 - l1), y, d, st.x_d, st.y_d, U_D) < 0.0
        assert q_value(l1 - 0.01 * (l2 - l1), y, d, st.x_d, st.y_d, U_D) < 0.0


def test_q_at_zero_is_positive_exactly_above_two_xd_over_yd(st: StabilitySet) -> None:
    dmin = st.delta_min
    assert dmin == pytest.approx(3.0968, abs=1e-4)
    for y in np.linspace(-50.0, 50.0, 41):
        for d in np.linspace(dmin + 1e-3, 30.0, 40):
            assert q_value(0.0, y, d, st.x_d, st.y_d, U_D) > 0.0
    # kappa (8), the weight of v^2 in V, is positive there too (it vanishes at 1.5 X_d / Y_d)
    assert kappa(dmin, st.x_d, st.y_d, U_D) > 0.0
    assert kappa(0.75 * dmin, st.x_d, st.y_d, U_D) == pytest.approx(0.0, abs=1e-12)


def test_lyapunov_derivative_is_negative_inside_the_set(st: StabilitySet) -> None:
    """Lemma 2: V = y^2/2 + kappa v^2/2 decreases along (16)-(17) for admissible mu."""
    rng = np.random.default_rng(7)
    xd, yd = st.x_d, st.y_d
    for _ in range(3000):
        y = rng.uniform(-50.0, 50.0)
        v = rng.uniform(-1.0, 1.0)
        d = rng.uniform(3.2, 10.0)
        l1, l2 = st.lambdas(y, d)
        mu = st.params.alpha * (l1 + rng.uniform(0.0, 1.0) * (l2 - l1))
        p = math.hypot(d, y)
        y_dot = -U_D / p * y + d / p * v
        v_dot = (-xd * U_D * d / p**3 - xd * mu / p**2) * y + (-yd + xd * d * d / p**3) * v
        k = kappa(d, xd, yd, U_D)
        v_dot_V = y * y_dot + k * v * v_dot + 0.5 * kappa_prime(d, xd, yd, U_D) * mu * v * v
        assert v_dot_V < 0.0, (y, v, d, mu)


def test_symbolic_roots_equal_the_float_gate(st: StabilitySet) -> None:
    ys, ds = ca.SX.sym('y'), ca.SX.sym('d')
    f = ca.Function('l', [ys, ds], list(lambda_roots(ys, ds, st.x_d, st.y_d, U_D, ca.sqrt,
                                                     ca.if_else)))
    for y, d in grid():
        l1, l2 = (float(x) for x in f(y, d))
        e1, e2 = st.lambdas(y, d)
        assert l1 == pytest.approx(e1, rel=1e-10) and l2 == pytest.approx(e2, rel=1e-10)


def test_admissible_interval_contains_zero_and_respects_bounds(st: StabilitySet) -> None:
    for y, d in grid():
        if not st.delta_in_bounds(d):
            continue
        iv = st.admissible_mu(y, d, dt=1.0)
        assert iv.low <= 0.0 <= iv.high
        assert st.params.delta1 - 1e-12 <= d + iv.low <= d + iv.high <= st.params.delta2 + 1e-12
        assert iv.high <= st.params.alpha * iv.lambda2 and iv.low >= -st.params.delta_bar
    assert not st.check_mu(4.0, 6.0, float('nan'), 1.0)
    assert st.check_mu(4.0, 6.0, 0.0, 1.0)  # zero is admissible
    assert not st.check_mu(4.0, 3.2, -0.01, 1.0)  # would leave [Delta1, Delta2]


@pytest.mark.parametrize('params, match', [
    (StabilityParams(delta1=3.0), r'delta1 = 3\.0 breaks Theorem 1: Delta1 must exceed 2 X_d / Y_d = 3\.0968'),
    (StabilityParams(delta1=5.0, delta2=5.0), r'delta2 = 5\.0 breaks Theorem 1: Delta2 must exceed'),
    (StabilityParams(alpha=1.0), r'alpha = 1\.0 breaks Theorem 1: alpha must be in \(0, 1\)'),
    (StabilityParams(alpha=0.0), r'alpha must be in \(0, 1\)'),
    (StabilityParams(delta_bar=0.0), r'Delta_bar must be > 0'),
])
def test_theorem_1_rules_are_named(params: StabilityParams, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        StabilitySet(VesselModel(), U_D, params)


def test_assumption_1_rules_are_named() -> None:
    # a strongly negative d23 makes X(u_d) > 0; negative sway damping makes Y(u_d) > 0
    model = VesselModel(VesselParams(d23=-6.0))
    assert model.X(U_D) > 0.0
    with pytest.raises(ParameterError, match=r'Assumption 1 needs X\(u_d\) < 0'):
        StabilitySet(model, U_D, StabilityParams())
    model = VesselModel(VesselParams(d22=-0.5))
    assert model.Y(U_D) > 0.0
    with pytest.raises(ParameterError, match=r'Assumption 1 needs Y\(u_d\) < 0'):
        StabilitySet(model, U_D, StabilityParams())


def test_delta_integrator_clamps_every_step_and_counts(st: StabilitySet) -> None:
    clamp = DeltaIntegrator(st, 3.3, clamp=True)
    faithful = DeltaIntegrator(st, 3.3, clamp=False)
    for _ in range(100):  # a mu that drives Delta below Delta1
        clamp.step(-1.0, 4.0, 0.005)
        faithful.step(-1.0, 4.0, 0.005)
    assert clamp.delta == pytest.approx(st.params.delta1, abs=1e-12)
    assert clamp.violations == 0
    assert faithful.delta < st.params.delta1
    assert faithful.violations > 0
    with pytest.raises(ParameterError, match=r'initial Delta = 2\.0 must lie in'):
        DeltaIntegrator(st, 2.0)

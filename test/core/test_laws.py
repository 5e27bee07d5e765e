"""The laws of core/laws.py evaluated both ways: floats (what the reference objects run) against
CasADi SX (what the compiled engine composes), on the same inputs, and the reference objects
against the float laws to the bit."""

from __future__ import annotations

import inspect
import math

import casadi as ca
import numpy as np
import pytest

from los_mpc_guidance.core import fast_engine, laws
from los_mpc_guidance.core.frames import odometry_fields
from los_mpc_guidance.core.guidance import Autopilot, GuidanceParams, StraightPath
from los_mpc_guidance.core.laws import FLOAT, SX
from los_mpc_guidance.core.model import VesselModel, VesselParams, plant_rhs
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.errors import InputError

MODEL = VesselModel(VesselParams(d11=0.9, d22=3.1))
SSET = StabilitySet(VesselModel(), 0.2, StabilityParams())
RNG = np.random.default_rng(7)


def _sx(n_in: int, law, n_out: int) -> ca.Function:  # type: ignore[no-untyped-def]
    """``law(*symbols)`` (its first ``n_out`` results) as a CasADi function."""
    xs = [ca.SX.sym(f'a{i}') for i in range(n_in)]
    out = law(*xs)
    return ca.Function('law', xs, [ca.vertcat(*out[:n_out])])


def _agree(f: ca.Function, args: list[float], want: tuple[float, ...], rtol: float = 1e-12
           ) -> None:
    got = np.array(f(*args)).ravel()
    np.testing.assert_allclose(got, np.array(want, dtype=float), rtol=rtol, atol=1e-14)


@pytest.mark.parametrize('mode', ['los', 'ilos'])
def test_the_autopilot_law_is_the_same_over_floats_and_casadi(mode: str) -> None:
    g = GuidanceParams(mode=mode)
    ap = Autopilot(MODEL, g)
    gc = g.coeffs()

    def sym(y, psi, u, v, r, delta, mu, course, y_int):  # type: ignore[no-untyped-def]
        ref = (laws.ilos_reference_law(gc.sigma, SX) if mode == 'ilos'
               else laws.los_reference_law(SX))
        return laws.autopilot(MODEL.coeffs, gc, ref, y, psi, u, v, r, delta, mu, course,
                              y_int, SX)
    f = _sx(9, sym, 8)
    for _ in range(50):
        a = [RNG.normal(0, 5), RNG.uniform(-3.2, 3.2), RNG.uniform(0.0, 0.5),
             RNG.normal(0, 0.05), RNG.normal(0, 0.1), RNG.uniform(3.2, 10.0),
             RNG.normal(0, 0.5), RNG.uniform(-3.0, 3.0), RNG.normal(0, 20.0)]
        want = ap.compute(*a)
        got = np.array(f(*a)).ravel()
        # angles near the wrap point may land on either side: compare those modulo 2 pi
        for i, (x, w) in enumerate(zip(got, want)):
            if i in (4, 6):
                assert abs(laws.wrap(float(x) - w, FLOAT)) <= 1e-12
            else:
                assert x == pytest.approx(w, rel=1e-12, abs=1e-12), i


def test_the_roots_and_the_admissible_interval_are_the_same_over_floats_and_casadi() -> None:
    c = SSET.coeffs

    def sym(y, delta, dt):  # type: ignore[no-untyped-def]
        return laws.admissible_interval(*laws.roots(y, delta, c, SX), delta, dt, c, SX)
    f = _sx(3, sym, 4)
    for _ in range(200):
        y = RNG.normal() * 10.0 ** RNG.integers(-6, 4)
        delta, dt = RNG.uniform(3.2, 10.0), RNG.choice([0.005, 0.02, 1.0])
        _agree(f, [y, delta, dt], tuple(SSET.admissible_mu(y, delta, dt)), rtol=1e-11)


def test_the_vessel_model_is_the_same_over_floats_and_casadi() -> None:
    def sym(x, y, psi, u, v, r, t_u, t_r, cn, ce):  # type: ignore[no-untyped-def]
        return laws.plant_rhs(MODEL.coeffs, [x, y, psi, u, v, r], t_u, t_r, (cn, ce), SX)
    f = _sx(10, sym, 6)
    for _ in range(50):
        a = list(RNG.normal(0, 1, 10))
        _agree(f, a, tuple(plant_rhs(MODEL, a[:6], a[6:8], (a[8], a[9]))))
    # the matrix form of (2), the reference the scalar form was derived against
    nu, thrust = np.array([0.2, 0.01, -0.03]), np.array([1.0, -2.0])
    np.testing.assert_allclose(laws.nu_dot(MODEL.coeffs, *nu, *thrust),
                               MODEL.nu_dot_matrix(nu, thrust), rtol=1e-12, atol=1e-15)


def test_path_errors_wrap_and_the_wire_heading_are_the_same_over_floats_and_casadi() -> None:
    path = StraightPath(1.0, -2.0, 0.7)
    f = _sx(2, lambda x, y: laws.path_errors(x, y, path.coeffs), 2)
    w = _sx(1, lambda a: (laws.wrap(a, SX), laws.wire_heading(a, SX)), 2)
    for _ in range(50):
        x, y, a = RNG.normal(0, 50, 3)
        _agree(f, [x, y], path.errors(x, y))
        wire = odometry_fields([0.0, 0.0, a, 0.0, 0.0, 0.0]).to_ned().psi
        _agree(w, [a], (laws.wrap(a, FLOAT), wire), rtol=1e-13)
    for a in (-1e-300, -math.pi, math.pi, 7.0 * math.pi):  # the wrap's edges, as floats
        assert float(w(a)[0]) == laws.wrap(a, FLOAT)


def test_a_float_check_raises_and_a_symbolic_one_does_not() -> None:
    with pytest.raises(InputError, match='beyond the float range'):
        laws.los(1.0, 1e-300, 1e308, -1e308, 0.0, 0.0, FLOAT)  # psi_d_ddot overflows
    out = laws.los(*[ca.SX.sym(n) for n in 'abcdef'], SX)  # builds, checks nothing
    assert len(out) == 3


def test_the_compiled_step_has_no_arithmetic_of_its_own() -> None:
    """The compiled engine composes the laws: no trigonometry, square root or LOS arithmetic
    is written in fast_engine.py (the hand transcription is gone)."""
    src = inspect.getsource(fast_engine)
    for name in ('ca.atan', 'ca.sin', 'ca.cos', 'ca.sqrt', 'ca.fmod', 'delta * delta'):
        assert name not in src, name

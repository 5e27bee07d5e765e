"""Vessel model (paper eqs. 1-3, vessel_model.md): known answers and the derived forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from los_mpc_guidance.core.model import (PUBLISHED_D22, PUBLISHED_D23, VesselModel, VesselParams,
                                         plant_rhs)
from los_mpc_guidance.errors import ParameterError


def test_paper_numbers_are_reproduced() -> None:
    m = VesselModel()
    assert m.X(0.2) == pytest.approx(-0.144, abs=5e-7)
    assert m.Y(0.2) == pytest.approx(-0.093, abs=5e-7)
    assert 2.0 * m.X_d(0.2) / m.Y_d(0.2) == pytest.approx(3.097, abs=5e-4)
    assert m.eps == pytest.approx(0.0459822, abs=1e-7)
    # the affine forms of vessel_model.md
    assert (m.x1, m.x0) == pytest.approx((-0.762558, 0.008512), abs=1e-6)
    assert (m.y1, m.y0) == pytest.approx((-0.047056, -0.083589), abs=1e-6)


def test_published_identification_gives_the_documented_mismatch() -> None:
    m = VesselModel(VesselParams(d22=PUBLISHED_D22, d23=PUBLISHED_D23))
    assert m.X(0.2) == pytest.approx(-0.376, abs=5e-4)
    assert m.Y(0.2) == pytest.approx(-0.036, abs=5e-4)
    assert not m.params.is_dissipative()
    assert VesselParams().is_dissipative()


def test_shift_removes_the_inputs_from_sway() -> None:
    m = VesselModel()
    assert np.abs(m.G[1]).max() < 1e-15
    # and without the shift they would enter sway
    b = VesselParams().input_matrix()
    assert abs((np.linalg.inv(VesselParams().mass_matrix()) @ b)[1, 1]) > 1e-3


@pytest.mark.parametrize('params', [VesselParams(), VesselParams(m11=30.0, d33=2.5, y_delta=-0.3),
                                    VesselParams(d22=PUBLISHED_D22, d23=PUBLISHED_D23)])
def test_derived_forms_match_direct_evaluation(params: VesselParams) -> None:
    """F_u, F_r, X(u), Y(u) of (3) against M_P^-1 (B_P T - C_P nu - D_P nu)."""
    m = VesselModel(params)
    rng = np.random.default_rng(1)
    for _ in range(200):
        nu = rng.uniform([-0.5, -0.3, -0.5], [1.0, 0.3, 0.5])
        thrust = rng.uniform(-5.0, 5.0, 2)
        direct = m.nu_dot_matrix(nu, thrust)
        u, v, r = nu
        tau = m.G @ thrust
        assert direct[0] == pytest.approx(m.F_u(u, v, r) + tau[0], rel=1e-12, abs=1e-12)
        assert direct[1] == pytest.approx(m.Y(u) * v + m.X(u) * r, rel=1e-12, abs=1e-12)
        assert direct[2] == pytest.approx(m.F_r(u, v, r) + tau[2], rel=1e-12, abs=1e-12)
        assert m.nu_dot(u, v, r, *thrust) == pytest.approx(direct, rel=1e-12, abs=1e-12)
        t_u, t_r = m.thrust_from_tau(tau[0], tau[2])
        assert (t_u, t_r) == pytest.approx(tuple(thrust), rel=1e-10, abs=1e-10)


def test_plant_rhs_kinematics_and_current() -> None:
    m = VesselModel()
    xv = [1.0, 2.0, math.pi / 2, 0.2, 0.05, 0.0]
    f = plant_rhs(m, xv, [0.0, 0.0])
    # heading east (NED psi = pi/2): surge moves east, starboard sway moves south
    assert f[0] == pytest.approx(-0.05) and f[1] == pytest.approx(0.2)
    g = plant_rhs(m, xv, [0.0, 0.0], current_ned=(0.1, -0.3))
    assert g[0] - f[0] == pytest.approx(0.1) and g[1] - f[1] == pytest.approx(-0.3)
    assert g[3:] == f[3:]


@pytest.mark.parametrize('changes, match', [
    ({'m11': 0.0}, r'vessel\.m11 = 0\.0 must be > 0'),
    ({'d11': float('nan')}, r'vessel\.d11 .* finite'),
    ({'m23': 20.0}, 'positive definite'),
])
def test_bad_vessel_parameters_are_named(changes: dict[str, float], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        VesselParams(**changes)

"""Path geometry, LOS guidance (6) and the autopilot (4)-(5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from los_mpc_guidance.core.closed_loop import ClosedLoopConstants, xi_matrix
from los_mpc_guidance.core.guidance import (Autopilot, GuidanceParams, StraightPath,
                                            los_reference, wrap_angle)
from los_mpc_guidance.core.integrators import rk4_step
from los_mpc_guidance.core.model import VesselModel, plant_rhs
from los_mpc_guidance.errors import ParameterError


def test_path_errors_for_any_course() -> None:
    # the paper's case: path = x-axis
    assert StraightPath().errors(3.0, 4.0) == pytest.approx((3.0, 4.0))
    # path heading east (NED course pi/2) through (1, 1): a point to the south is to starboard
    p = StraightPath(1.0, 1.0, math.pi / 2)
    along, cross = p.errors(-1.0, 5.0)
    assert along == pytest.approx(4.0) and cross == pytest.approx(2.0)
    assert p.relative_heading(math.pi / 2 + 0.1) == pytest.approx(0.1)
    assert p.relative_heading(-math.pi) == pytest.approx(math.pi / 2 - 2 * math.pi + 2 * math.pi)
    rng = np.random.default_rng(3)
    for _ in range(100):
        c = rng.uniform(-math.pi, math.pi)
        path = StraightPath(rng.uniform(-5, 5), rng.uniform(-5, 5), c)
        x, y = rng.uniform(-50, 50, 2)
        a, e = path.errors(x, y)
        # rebuild the point from (along, cross)
        assert path.x0 + a * math.cos(c) - e * math.sin(c) == pytest.approx(x)
        assert path.y0 + a * math.sin(c) + e * math.cos(c) == pytest.approx(y)


def test_wrap_angle() -> None:
    for a in (-7.0, -math.pi, -1.0, 0.0, 2.0, math.pi - 1e-9, 9.5):
        w = wrap_angle(a)
        assert -math.pi <= w < math.pi
        assert math.sin(w) == pytest.approx(math.sin(a)) and math.cos(w) == pytest.approx(math.cos(a))


def test_los_derivatives_match_finite_differences() -> None:
    """psi_d, psi_d_dot and psi_d_ddot of (6) along smooth y(t), Delta(t) (Delta_dot = mu)."""
    def y_of(t: float) -> float:
        return 4.0 * math.cos(0.3 * t) + 0.5 * t

    def y1(t: float) -> float:
        return -1.2 * math.sin(0.3 * t) + 0.5

    def y2(t: float) -> float:
        return -0.36 * math.cos(0.3 * t)

    mu = -0.07
    h = 1e-4
    for t in (0.0, 1.3, 4.0, 9.1):
        def ref(tt: float):  # type: ignore[no-untyped-def]
            return los_reference(y_of(tt), 6.0 + mu * tt, y1(tt), mu, y2(tt))
        r0 = ref(t)
        assert r0.psi_d == pytest.approx(-math.atan(y_of(t) / (6.0 + mu * t)))
        d_fd = (ref(t + h).psi_d - ref(t - h).psi_d) / (2 * h)
        dd_fd = (ref(t + h).psi_d_dot - ref(t - h).psi_d_dot) / (2 * h)
        assert r0.psi_d_dot == pytest.approx(d_fd, rel=1e-6, abs=1e-9)
        assert r0.psi_d_ddot == pytest.approx(dd_fd, rel=1e-5, abs=1e-8)


def test_autopilot_makes_the_heading_error_follow_13() -> None:
    """With the nominal plant, xi = (u - u_d, psi - psi_d, r - psi_d_dot) obeys the linear (13)."""
    model = VesselModel()
    gp = GuidanceParams()
    ap = Autopilot(model, gp)
    path = StraightPath()
    delta, mu = 5.0, 0.0
    xv = [0.0, 6.0, 0.4, 0.5, 0.05, -0.1]  # off the path, wrong heading, too fast, turning
    dt = 1e-3

    def xi_of(xv: list[float]) -> np.ndarray:
        _, y = path.errors(xv[0], xv[1])
        out = ap.compute(y, xv[2], xv[3], xv[4], xv[5], delta, mu)
        return np.array([xv[3] - gp.u_d, out.heading_error, xv[5] - out.psi_d_dot]), out

    xi0, _ = xi_of(xv)
    a = xi_matrix(ClosedLoopConstants.from_model(model, gp))
    for k in range(1, 3001):
        _, out = xi_of(xv)
        thrust = (out.thrust_u, out.thrust_r)
        xv = list(rk4_step(lambda s: np.asarray(plant_rhs(model, s, thrust)),
                           np.asarray(xv, dtype=float), dt))
        if k % 500 == 0:
            xi, _ = xi_of(xv)
            expected = expm(a * k * dt) @ xi0
            # the commands are held over each 1-ms step, so (13) holds to O(dt)
            assert xi == pytest.approx(expected, abs=2e-3 * np.abs(xi0).max()), k * dt


def test_autopilot_outputs_are_finite_for_extreme_states() -> None:
    ap = Autopilot(VesselModel(), GuidanceParams())
    for y, psi, u, v, r, d, mu in [(1e4, 3.1, 0.0, 0.0, 0.0, 3.2, -5.0), (-500.0, -3.1, 2.0, 1.0, 1.0, 10.0, 0.1),
                                   (0.0, 0.0, 0.2, 0.0, 0.0, 3.2, 0.0)]:
        out = ap.compute(y, psi, u, v, r, d, mu)
        assert all(math.isfinite(x) for x in out)


def test_guidance_params_are_validated() -> None:
    with pytest.raises(ParameterError, match=r'guidance\.u_d = 0\.0 must be a finite number > 0'):
        GuidanceParams(u_d=0.0)
    with pytest.raises(ParameterError, match=r'guidance\.k_r'):
        GuidanceParams(k_r=-1.0)
    with pytest.raises(ParameterError, match=r'path\.course'):
        StraightPath(course=float('inf'))

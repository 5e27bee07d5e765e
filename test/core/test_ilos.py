"""Integral LOS (issue 11, part 2; Borhaug, Pavlov and Pettersen 2008), as core tests: the
parameters, the exact derivatives of the ILOS heading for the autopilot (5) against finite
differences, the anti-windup rate, and closed loops in a 0.05 m/s cross current (the
steady cross-track error below 0.01 m with ILOS, not with LOS; with constant Delta, with the
MPC and on each leg of a route), and in still water (ILOS converges too)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from los_mpc_guidance.core.guidance import (Autopilot, GuidanceParams, ilos_reference,
                                            los_error, los_reference)
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.route import Route, RouteParams
from los_mpc_guidance.core.simulation import SimConfig, SimResult, simulate
from los_mpc_guidance.errors import InputError, ParameterError

#: a current of 0.05 m/s across the paper's path (the path runs north, the current east)
CROSS = (0.0, 0.05)
#: 50-Hz control, 0.02-s plant steps: the slow runs below cost seconds, not minutes
FAST = {'dt': 0.02, 'control_rate': 50.0}
ILOS = GuidanceParams(mode='ilos')


#: the long MPC runs' engine (test_fast_engine.py holds it equal to the reference with ILOS, in
#: a cross current and on routes)
COMPILED = 'compiled'

def steady(res: SimResult, last_s: float = 50.0) -> float:
    """max |y| over the last ``last_s`` seconds, m."""
    return float(np.abs(res.cross_track[res.t >= res.t[-1] - last_s]).max())


@pytest.mark.parametrize('kw, match', [
    ({'mode': 'pid'}, r"guidance\.mode = 'pid' must be one of \['los', 'ilos'\]"),
    ({'ilos_gain': 0.0}, r'guidance\.ilos_gain = 0\.0 must be a finite number > 0 \(the ILOS '
                         r'integral gain sigma, m/s\)'),
    ({'ilos_gain': math.nan}, r'guidance\.ilos_gain = nan'),
])
def test_bad_ilos_parameters_are_refused(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        GuidanceParams(**kw)  # type: ignore[arg-type]


def test_the_ilos_derivatives_are_exact() -> None:
    """psi_d_dot, psi_d_ddot and y_int_dot along a trajectory, against finite differences of
    psi_d = -atan((y + sigma y_int) / Delta) with y_int integrated from its own law."""
    sigma, mu = 0.05, 0.3

    def y_of(t: float) -> tuple[float, float, float]:
        return 2.0 + 0.1 * t - 0.02 * t * t, 0.1 - 0.04 * t, -0.04

    def delta_of(t: float) -> float:
        return 5.0 + mu * t

    def rhs(t: float, z: np.ndarray) -> list[float]:
        y = y_of(t)[0]
        e = y + sigma * z[0]
        return [delta_of(t) * y / (e * e + delta_of(t) ** 2)]

    sol = solve_ivp(rhs, (0.0, 2.0), [3.0], rtol=1e-12, atol=1e-12, dense_output=True)

    def at(t: float) -> tuple[float, float, float]:
        y, y_dot, y_ddot = y_of(t)
        ref = ilos_reference(y, float(sol.sol(t)[0]), delta_of(t), y_dot, mu, y_ddot, sigma)
        return ref.ref.psi_d, ref.ref.psi_d_dot, ref.y_int_dot

    t, h = 1.0, 1e-3
    (p_m, d_m, _), (p0, d0, yi_dot), (p_p, d_p, _) = at(t - h), at(t), at(t + h)
    psi_d = -math.atan((y_of(t)[0] + sigma * float(sol.sol(t)[0])) / delta_of(t))
    assert p0 == pytest.approx(psi_d, abs=1e-14)
    assert d0 == pytest.approx((p_p - p_m) / (2 * h), rel=1e-6)
    y, y_dot, y_ddot = y_of(t)
    ref = ilos_reference(y, float(sol.sol(t)[0]), delta_of(t), y_dot, mu, y_ddot, sigma)
    assert ref.ref.psi_d_ddot == pytest.approx((d_p - d_m) / (2 * h), rel=1e-5)
    assert ref.ref.psi_d_ddot == pytest.approx((p_p - 2 * p0 + p_m) / h ** 2, rel=1e-4)
    assert yi_dot == pytest.approx(rhs(t, sol.sol(t))[0], rel=1e-14)
    # y_int = 0: the ILOS heading is (6)'s
    assert ilos_reference(y, 0.0, 5.0, y_dot, mu, y_ddot, sigma).ref.psi_d == \
        los_reference(y, 5.0, y_dot, mu).psi_d


def test_the_anti_windup_rate_shrinks_far_from_the_path() -> None:
    rate = [ilos_reference(y, 0.0, 4.0, 0.0, 0.0, 0.0, 0.05).y_int_dot
            for y in (0.1, 4.0, 40.0, 400.0)]
    assert rate[0] == pytest.approx(4.0 * 0.1 / (0.01 + 16.0))
    assert rate[1] == pytest.approx(0.5) and rate[1] > rate[2] > rate[3]  # max at |e| = Delta
    assert rate[3] < 0.011
    with pytest.raises(InputError, match='sigma > 0'):
        ilos_reference(1.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0)


def test_the_autopilot_steers_by_the_ilos_angle_and_los_error_picks_the_variable() -> None:
    ap = Autopilot(VesselModel(), ILOS)
    out = ap.compute(0.5, 0.0, 0.2, 0.0, 0.0, 4.0, 0.0, 0.3, y_int=10.0)
    e = 0.5 + 0.05 * 10.0
    assert out.psi_d == pytest.approx(0.3 - math.atan(e / 4.0))
    assert out.y_int_dot == pytest.approx(4.0 * 0.5 / (e * e + 16.0))
    assert los_error(0.5, 10.0, ILOS) == e and los_error(0.5, 10.0, GuidanceParams()) == 0.5
    los = Autopilot(VesselModel(), GuidanceParams()).compute(0.5, 0.0, 0.2, 0.0, 0.0, 4.0, 0.0)
    assert los.y_int_dot == 0.0
    assert los == Autopilot(VesselModel(), GuidanceParams()).compute(
        0.5, 0.0, 0.2, 0.0, 0.0, 4.0, 0.0, y_int=99.0)  # LOS ignores the integral state


def test_constant_delta_in_a_cross_current_ilos_removes_the_offset_los_keeps() -> None:
    kw = dict(FAST, duration=300.0, delta_mode='constant', delta0=3.2, current_ned=CROSS)
    los = simulate(SimConfig(**kw))  # type: ignore[arg-type]
    ilos = simulate(SimConfig(guidance=ILOS, **kw))  # type: ignore[arg-type]
    # LOS: the offset y = Delta tan(asin(V_c / u_d)) of a crab angle held by (6)
    assert steady(los) == pytest.approx(3.2 * math.tan(math.asin(0.25)), rel=0.05)
    assert steady(los) > 0.5
    assert steady(ilos) < 0.01
    # the integral holds the crab angle: sigma y_int = Delta tan(asin(V_c / u_d))
    assert 0.05 * ilos.y_int[-1] == pytest.approx(3.2 * math.tan(math.asin(0.25)), rel=0.05)


def test_mpc_in_a_cross_current_ilos_below_a_centimetre_without_violations() -> None:
    ilos = simulate(SimConfig(duration=350.0, current_ned=CROSS, guidance=ILOS, **FAST),
                    engine=COMPILED)
    assert steady(ilos) < 0.01
    assert ilos.violations_at_samples == 0 and ilos.violations_at_steps == 0
    p = ilos.config.stability
    assert p.delta1 - 1e-9 <= ilos.delta.min() and ilos.delta.max() <= p.delta2 + 1e-9
    los = simulate(SimConfig(duration=150.0, current_ned=CROSS, **FAST), engine=COMPILED)
    assert steady(los) > 0.5 and los.violations_at_samples == 0


def test_still_water_ilos_converges_like_los() -> None:
    """From the paper's y(0) = 4 m: both reach the path; ILOS overshoots (the integral
    winds up on the approach: measured 0.62 m) and settles later (190 s against 58 s)."""
    ilos = simulate(SimConfig(duration=250.0, guidance=ILOS, **FAST), engine=COMPILED)
    m = ilos.metrics()
    assert m['settling_time_0.05_s'] is not None and m['settling_time_0.05_s'] < 230.0
    assert m['overshoot_m'] < 0.7
    assert abs(ilos.y_int[-1]) < 1.0  # winding down: sigma y_int < 0.05 m
    assert ilos.violations_at_samples == 0 and ilos.violations_at_steps == 0


def test_on_each_leg_of_a_route_ilos_removes_the_offset() -> None:
    """A 70-m leg north and back (a hairpin), the current across both: the integral is reset
    at the switch and rebuilt on the new leg (the crab angle changes side)."""
    route = Route(((0.0, 0.0), (70.0, 0.0), (0.0, 0.0)), RouteParams(switch_distance=3.0))
    kw = dict(FAST, duration=700.0, delta_mode='constant', delta0=3.2, y0=0.0, route=route,
              current_ned=CROSS)
    for guidance, below in ((GuidanceParams(), False), (ILOS, True)):
        res = simulate(SimConfig(guidance=guidance, **kw))  # type: ignore[arg-type]
        assert len(res.switch_t) == 1
        for leg in (0, 1):
            on = res.leg == leg
            end = res.t[on][-1]
            tail = float(np.abs(res.cross_track[on & (res.t >= end - 30.0)]).max())
            assert (tail < 0.01) == below, (guidance.mode, leg, tail)
        k = int(round(res.switch_t[0] / res.config.control_period))
        assert res.y_int[k] == 0.0  # reset at the switch

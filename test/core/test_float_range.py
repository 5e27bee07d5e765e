"""No crash from any float (issue 10, A): over the whole finite float range - 1e308,
subnormals, values whose squares overflow - the core's functions give a finite result or a
named error (InputError), never ZeroDivisionError, OverflowError, NaN or inf."""

from __future__ import annotations

import math
import sys

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from los_mpc_guidance.core.controller import ControllerSettings, GuidanceController
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import (Autopilot, GuidanceParams, StraightPath,
                                            los_reference, wrap_angle)
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.plausibility import PlausibilityParams
from los_mpc_guidance.core.stability import DeltaIntegrator, StabilityParams, StabilitySet
from los_mpc_guidance.errors import InputError

MODEL = VesselModel()
GUIDANCE = GuidanceParams()
SSET = StabilitySet(MODEL, GUIDANCE.u_d, StabilityParams())
P = SSET.params
MAX = sys.float_info.max
EXTREMES = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-200, 1e-155, 1.0, 3.2,
            10.0, 1e77, 1e155, 1.3407807929942596e154, 1e200, 1e300, 1e308, MAX, -1e155,
            -1e308, -MAX]
#: every finite float, with the extremes drawn often
ANY = st.one_of(st.sampled_from(EXTREMES),
                st.floats(allow_nan=False, allow_infinity=False))
POSITIVE = st.one_of(st.sampled_from([5e-324, 1e-300, 1e-9, 0.02, 1.0, 1e155, 1e308, MAX]),
                     st.floats(min_value=5e-324, allow_nan=False, allow_infinity=False))
#: Delta inside the domain of the roots, up to far above Delta2
IN_DOMAIN = st.floats(min_value=SSET.delta_min, max_value=1e6, exclude_min=True)
RUN = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


@RUN
@given(a=ANY)
def test_wrap_angle_is_in_minus_pi_pi(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi


@RUN
@given(y=ANY, delta=ANY, y_dot=ANY, mu=ANY, y_ddot=ANY, mu_dot=ANY)
@example(y=1e155, delta=6.0, y_dot=0.2, mu=0.0, y_ddot=0.0, mu_dot=0.0)
@example(y=5e-324, delta=5e-324, y_dot=0.0, mu=0.0, y_ddot=0.0, mu_dot=0.0)
@example(y=0.0, delta=0.0, y_dot=0.0, mu=0.0, y_ddot=0.0, mu_dot=0.0)
@example(y=1e308, delta=1e-50, y_dot=1e100, mu=-1e100, y_ddot=1e100, mu_dot=1e100)
@example(y=4.0, delta=6.0, y_dot=0.1, mu=-0.5, y_ddot=0.01, mu_dot=0.0)
def test_los_reference_finite_or_input_error(y: float, delta: float, y_dot: float, mu: float,
                                             y_ddot: float, mu_dot: float) -> None:
    try:
        ref = los_reference(y, delta, y_dot, mu, y_ddot, mu_dot)
    except InputError:
        # accepted, whatever y: Delta >= 1e-50 m and rates within 1e100 (then |psi_d_dot| <=
        # 2e150 and |psi_d_ddot| <= 1e301: every derivative representable)
        assert not (delta >= 1e-50 and max(abs(y_dot), abs(mu), abs(y_ddot), abs(mu_dot))
                    <= 1e100), 'a representable LOS reference was refused'
        return
    assert delta > 0.0
    assert _finite(*ref)
    assert -math.pi / 2 <= ref.psi_d <= math.pi / 2


@RUN
@given(y=st.floats(-1e6, 1e6), delta=st.floats(0.1, 1e3), y_dot=st.floats(-10.0, 10.0),
       mu=st.floats(-10.0, 10.0), y_ddot=st.floats(-10.0, 10.0))
def test_scaled_los_reference_equals_the_direct_formula(y: float, delta: float, y_dot: float,
                                                        mu: float, y_ddot: float) -> None:
    n, d = delta * y_dot - y * mu, delta * delta + y * y
    ref = los_reference(y, delta, y_dot, mu, y_ddot)
    assert ref.psi_d == pytest.approx(-math.atan(y / delta), rel=1e-12, abs=1e-300)
    assert ref.psi_d_dot == pytest.approx(-n / d, rel=1e-9, abs=1e-12)
    direct = -(delta * y_ddot * d - n * 2.0 * (delta * mu + y * y_dot)) / (d * d)
    assert ref.psi_d_ddot == pytest.approx(direct, rel=1e-9, abs=1e-12)


@RUN
@given(y=ANY, delta=st.one_of(ANY, IN_DOMAIN))
@example(y=1e155, delta=6.0)  # the autopilot's crash of the issue (ZeroDivisionError)
@example(y=1e308, delta=10.0)
@example(y=5e-324, delta=3.2)
def test_lambdas_finite_or_input_error(y: float, delta: float) -> None:
    try:
        l1, l2 = SSET.lambdas(y, delta)
    except InputError:
        assert not (delta > SSET.delta_min * 1.001 and delta <= 1e3 and abs(y) <= 1e90), \
            'a representable state was refused'
        return
    assert _finite(l1, l2) and l1 < 0.0 < l2


@RUN
@given(y=ANY, delta=st.one_of(ANY, IN_DOMAIN, st.floats(P.delta1, P.delta2)),
       dt=st.one_of(st.none(), POSITIVE))
@example(y=1e155, delta=6.0, dt=0.02)
def test_admissible_mu_finite_and_contains_zero_in_the_box(y: float, delta: float,
                                                           dt: float | None) -> None:
    try:
        iv = SSET.admissible_mu(y, delta, dt)
    except InputError:
        # refused only outside the domain, or where (kappa X_d)^2 ~ Delta^6 overflows
        assert not SSET.delta_min < delta <= 1e40, 'a representable state was refused'
        return
    assert _finite(*iv)
    assert -P.delta_bar <= iv.low and iv.high <= P.delta_bar
    assert iv.lambda1 < 0.0 < iv.lambda2
    if P.delta1 <= delta <= P.delta2:
        assert iv.low <= 0.0 <= iv.high


@RUN
@given(y=ANY, delta=st.one_of(ANY, st.floats(P.delta1, P.delta2)), mu=ANY, dt=ANY)
def test_check_mu_is_a_bool_or_input_error_for_a_bad_dt(y: float, delta: float, mu: float,
                                                        dt: float) -> None:
    try:
        ok = SSET.check_mu(y, delta, mu, dt)
    except InputError:
        assert not dt > 0.0
        return
    assert isinstance(ok, bool)
    if ok:
        assert abs(mu) <= P.delta_bar + 1e-9 and SSET.delta_in_bounds(delta)
        assert P.delta1 - 1e-9 <= delta + dt * mu <= P.delta2 + 1e-9


@RUN
@given(clamp=st.booleans(), delta0=st.floats(P.delta1, P.delta2),
       steps=st.lists(st.tuples(ANY, ANY, st.one_of(ANY, POSITIVE)), min_size=1, max_size=20))
def test_delta_integrator_finite_and_in_its_boxes(clamp: bool, delta0: float,
                                                  steps: list[tuple[float, float, float]]
                                                  ) -> None:
    integ = DeltaIntegrator(SSET, delta0, clamp=clamp)
    for mu_cmd, y, dt in steps:
        try:
            mu = integ.step(mu_cmd, y, dt)
        except InputError:
            continue
        assert math.isfinite(mu) and abs(mu) <= P.delta_bar  # (12), in both modes
        assert math.isfinite(integ.delta)
        if clamp:
            assert P.delta1 - 1e-9 <= integ.delta <= P.delta2 + 1e-9  # (11)
    assert integ.violations <= integ.steps


@RUN
@given(y=ANY, psi=ANY, u=ANY, v=ANY, r=ANY, delta=st.one_of(ANY, st.floats(3.2, 10.0)),
       mu=ANY, course=ANY)
@example(y=1e155, psi=0.0, u=0.2, v=0.0, r=0.0, delta=6.0, mu=0.0, course=0.0)
@example(y=0.0, psi=0.0, u=1e155, v=1e155, r=1e155, delta=6.0, mu=0.0, course=0.0)
@example(y=4.0, psi=0.1, u=0.2, v=0.0, r=0.0, delta=6.0, mu=-0.5, course=0.3)
@example(y=-1e6, psi=1e308, u=-100.0, v=100.0, r=-100.0, delta=1e-3, mu=100.0, course=-1e308)
def test_autopilot_finite_or_input_error(y: float, psi: float, u: float, v: float, r: float,
                                         delta: float, mu: float, course: float) -> None:
    try:
        out = Autopilot(MODEL, GUIDANCE).compute(y, psi, u, v, r, delta, mu, course)
    except InputError:
        # accepted: any finite heading and course, |y| <= 1e6 m, speeds within 100 m/s and
        # 100 rad/s, 1e-3 <= Delta <= 1e6 m, |mu| <= 100 m/s (commands far from overflow)
        assert not (abs(y) <= 1e6 and max(abs(u), abs(v), abs(r), abs(mu)) <= 100.0
                    and 1e-3 <= delta <= 1e6), 'a representable state was refused'
        return
    assert _finite(*out)
    assert -math.pi <= out.heading_error < math.pi and -math.pi <= out.psi_d < math.pi


STATES = st.builds(NedState, x=ANY, y=ANY, psi=ANY, u=ANY, v=ANY, r=ANY)
OPS = st.lists(st.one_of(st.tuples(st.just('odom'), STATES, ANY),
                         st.tuples(st.just('mu'), ANY, ANY),
                         st.tuples(st.just('step'), ANY, st.none())),
               min_size=1, max_size=25)


@RUN
@given(clamp=st.booleans(), gate=st.booleans(), ops=OPS)
def test_controller_step_finite_delta_and_mu_in_their_boxes(clamp: bool, gate: bool,
                                                            ops: list[tuple[str, object, object]]
                                                            ) -> None:
    ctl = GuidanceController(MODEL, GUIDANCE, SSET, StraightPath(), 6.0,
                             ControllerSettings(clamp_per_step=clamp),
                             plausibility=PlausibilityParams() if gate else None)
    for op, a, b in ops:
        try:
            if op == 'odom':
                ctl.on_odometry(a, b)  # type: ignore[arg-type]
            elif op == 'mu':
                ctl.on_mu(a, b)  # type: ignore[arg-type]
            else:
                out = ctl.step(a)  # type: ignore[arg-type]
                if out is not None:
                    assert _finite(out.thrust_u, out.thrust_r, out.delta, out.mu_applied,
                                   out.mu_commanded, out.stamp)
                    assert abs(out.mu_applied) <= P.delta_bar
                    if out.commanded:
                        assert math.isfinite(out.cross_track)
        except InputError:
            pass
        assert P.delta1 <= ctl.delta <= P.delta2


def test_odometry_at_1e155_is_controlled_not_a_crash() -> None:
    """The issue's crash: odometry 1e155 m off the path made StabilitySet.lambdas divide by
    zero inside the autopilot (Delta^2 + y^2 overflowed). Scaled, the state is an ordinary one:
    LOS points straight at the path (psi_d = -pi/2), mu stays admissible, the commands are
    finite. (The plausibility gate, on by default, drops such odometry before it gets here:
    test_plausibility.py.)"""
    ctl = GuidanceController(MODEL, GUIDANCE, SSET, StraightPath(), 6.0, ControllerSettings(),
                             plausibility=None)
    ctl.on_mu(-0.5, 0.0)
    ctl.on_odometry(NedState(x=0.0, y=1e155, psi=0.0, u=0.2, v=0.0, r=0.0), 0.0)
    out = ctl.step(0.0)
    assert out is not None and out.commanded
    assert _finite(out.thrust_u, out.thrust_r) and out.thrust_r < 0.0  # turn to port
    assert out.mu_applied == -0.5  # inside the admissible interval there
    assert Autopilot(MODEL, GUIDANCE).compute(1e155, 0.0, 0.2, 0.0, 0.0, 6.0, 0.0).psi_d == \
        pytest.approx(-math.pi / 2)


def test_unrepresentable_state_gives_zero_commands_and_the_controller_runs_on() -> None:
    """Sway and yaw rates of 1e155 make v r overflow in F_u (3a): the control law refuses the
    state by name, the controller publishes zero commands, holds Delta, counts it and keeps
    running."""
    ctl = GuidanceController(MODEL, GUIDANCE, SSET, StraightPath(), 6.0, ControllerSettings(),
                             plausibility=None)
    ctl.on_mu(-0.5, 0.0)
    ctl.on_odometry(NedState(x=0.0, y=4.0, psi=0.0, u=0.2, v=1e155, r=1e155), 0.0)
    out = ctl.step(0.0)
    assert out is not None and not out.commanded and (out.thrust_u, out.thrust_r) == (0.0, 0.0)
    assert ctl.status.nonfinite_commands == 1 and out.mu_applied == 0.0
    assert any('cannot use this state' in e for e in ctl.status.take_events())
    ctl.on_odometry(NedState(x=0.0, y=4.0, psi=0.0, u=0.2, v=0.0, r=0.0), 0.02)
    out = ctl.step(0.02)
    assert ctl.delta == 6.0  # held over the refused step
    assert out is not None and out.commanded and out.thrust_r < 0.0  # good odometry: turn

"""The parameter rules of the core dataclasses (docs/parameters.md): each value just inside its
bound is accepted, just outside refused with a message naming the parameter and the rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from los_mpc_guidance.core.controller import ControllerSettings
from los_mpc_guidance.core.frames import EnuPath, NedState
from los_mpc_guidance.core.model import VesselModel, VesselParams
from los_mpc_guidance.core.plant import Plant
from los_mpc_guidance.core.plausibility import (YAW_RATE_MARGIN, OdometryGate, PlausibilityParams,
                                                check_current, check_point, check_state,
                                                check_vessel, steady_state, top_speed,
                                                top_yaw_rate)
from los_mpc_guidance.core.rules import TURN, finite_angle, require_bool
from los_mpc_guidance.core.simulation import SimConfig
from los_mpc_guidance.errors import ParameterError

P = PlausibilityParams()
V = VesselParams()
TOP = top_speed(V)  # 2.78 m/s


def above(x: float) -> float:
    return math.nextafter(x, math.inf)


def below(x: float) -> float:
    return math.nextafter(x, -math.inf)


@pytest.mark.parametrize('value', ['false', 'true', 0, 1, None, 'False'])
def test_a_boolean_refuses_anything_but_a_bool(value: object) -> None:
    with pytest.raises(ParameterError, match=r'^x\.flag = .* must be a boolean, true or false'):
        require_bool('x.flag', value)
    require_bool('x.flag', False)
    require_bool('x.flag', True)


def test_core_dataclasses_refuse_a_string_boolean() -> None:
    """``bool("false")`` is True: a string must never pass as the opposite mode."""
    with pytest.raises(ParameterError, match=r"^clamp_per_step = 'false' must be a boolean"):
        ControllerSettings(clamp_per_step='false')  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"^sim\.clamp_per_step = 'false' must be a boolean"):
        SimConfig(clamp_per_step='false')  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"^sim\.wire_frames = 'true' must be a boolean"):
        SimConfig(wire_frames='true')  # type: ignore[arg-type]
    assert ControllerSettings(clamp_per_step=False).clamp_per_step is False


@pytest.mark.parametrize('ok, bad', [(TURN, above(TURN)), (-TURN, below(-TURN))])
def test_an_angle_is_finite_within_one_turn(ok: float, bad: float) -> None:
    finite_angle('path.course', ok)
    for v in (bad, 1e308, math.inf, math.nan):
        with pytest.raises(ParameterError,
                           match=r'^path\.course = .* must be a finite angle within one turn '
                                 r'either way, \[-2 pi, 2 pi\]'):
            finite_angle('path.course', v)


def test_the_path_point_and_course_have_physical_ranges() -> None:
    EnuPath(1e150, -1e150, TURN)
    assert EnuPath(0.0, 0.0, 1.5 * math.pi).to_ned().course == pytest.approx(
        EnuPath(0.0, 0.0, -0.5 * math.pi).to_ned().course)  # wrapped
    with pytest.raises(ParameterError, match=r'^path\.x0 = 1e\+308 must be a finite number of m '
                                             r'within 1e150'):
        EnuPath(1e308, 0.0, 0.0)
    with pytest.raises(ParameterError, match=r'^path\.y0 = .* within 1e150'):
        EnuPath(0.0, above(1e150), 0.0)
    with pytest.raises(ParameterError, match=r'^path\.course = 1e\+308 must be a finite angle'):
        EnuPath(0.0, 0.0, 1e308)


def test_a_position_lies_inside_max_position() -> None:
    m = P.max_position
    check_point('path.x0, path.y0', m, -m, P)
    for x, y in ((above(m), 0.0), (0.0, below(-m)), (1e308, 0.0)):
        with pytest.raises(ParameterError,
                           match=r'^path\.x0, path\.y0 = .* must lie within '
                                 r'plausibility\.max_position = 100000 m'):
            check_point('path.x0, path.y0', x, y, P)


def test_an_initial_speed_and_yaw_rate_lie_inside_the_gate() -> None:
    check_state('initial', P.max_speed, 0.0, P.max_yaw_rate, P)
    check_state('initial', 0.0, -P.max_speed, -P.max_yaw_rate, P)
    with pytest.raises(ParameterError, match=r'^initial\.u, initial\.v = \(1e\+200, 0\.0\) m/s: '
                                             r'the speed .* at most plausibility\.max_speed'):
        check_state('initial', 1e200, 0.0, 0.0, P)
    with pytest.raises(ParameterError, match=r'at most plausibility\.max_speed = 3 m/s'):
        check_state('initial', above(P.max_speed), 0.0, 0.0, P)
    with pytest.raises(ParameterError, match=r'^initial\.r = .* at most '
                                             r'plausibility\.max_yaw_rate = 15 rad/s'):
        check_state('initial', 0.2, 0.0, below(-P.max_yaw_rate), P)


def test_a_current_leaves_the_vessel_inside_the_speed_gate() -> None:
    """Over ground the vessel at full thrust makes top speed + |current|: that is what the
    jump rule bounds by max_speed."""
    room = P.max_speed - TOP
    check_current('current', room, 0.0, V, P)
    check_current('current', 0.0, -room, V, P)
    for cx, cy in ((above(room), 0.0), (1e308, 0.0), (0.0, -1e308), (room, 1e-3)):
        with pytest.raises(ParameterError,
                           match=r'^current\.x, current\.y = .* must be at most '
                                 r'plausibility\.max_speed - vessel\.max_thrust_u / '
                                 r'vessel\.d11 = 3 - 2\.778 = 0\.2222 m/s'):
            check_current('current', cx, cy, V, P)


def test_the_top_yaw_rate_is_the_steady_turn_at_full_moment() -> None:
    model = VesselModel(V)
    u, v, r = steady_state(model, V.max_thrust_u, V.max_thrust_r)
    assert np.allclose(model.nu_dot(u, v, r, V.max_thrust_u, V.max_thrust_r), 0.0, atol=1e-9)
    assert top_yaw_rate(V) == pytest.approx(10.4915, abs=1e-3)
    # the yaw rate grows with the moment: half the moment, a slower turn
    assert top_yaw_rate(V.replace(max_thrust_r=10.0)) < top_yaw_rate(V)


def test_max_yaw_rate_must_clear_the_top_yaw_rate_by_the_margin() -> None:
    need = YAW_RATE_MARGIN * top_yaw_rate(V)  # 11.02 rad/s
    check_vessel(V, PlausibilityParams(max_yaw_rate=above(need)))
    check_vessel(V, P)  # the default, 15 rad/s
    with pytest.raises(ParameterError,
                       match=r'^plausibility\.max_yaw_rate = 5\.0 rad/s is below 1\.05 x the top '
                             r'yaw rate of the vessel under its actuator limits \(steady state '
                             r'of \(2\) at vessel\.max_thrust_r = 20\.0 N m: 10\.49 rad/s\), '
                             r'11\.02 rad/s'):
        check_vessel(V, PlausibilityParams(max_yaw_rate=5.0))
    with pytest.raises(ParameterError, match=r'plausibility\.max_yaw_rate'):
        check_vessel(V, PlausibilityParams(max_yaw_rate=below(need)))
    with pytest.raises(ParameterError, match=r"max_speed = 2\.0 m/s is below the vessel's top"):
        check_vessel(V, PlausibilityParams(max_speed=2.0))


@pytest.mark.parametrize('max_yaw_rate, dropped', [(15.0, False), (10.0, True)])
def test_the_gate_passes_the_plant_at_full_moment_iff_the_rule_holds(max_yaw_rate: float,
                                                                     dropped: bool) -> None:
    """The plant from rest at full surge and yaw moment for 30 s (its odometry at 50 Hz)
    through the gate: with a max_yaw_rate the rule accepts nothing is dropped; with one it
    refuses (10 rad/s, below the 10.49 rad/s turn) the genuine odometry is dropped. RK4: the
    model itself (explicit Euler at 5 ms does not hold this lightly damped turn: it diverges)."""
    params = PlausibilityParams(max_yaw_rate=max_yaw_rate)
    refused = True
    try:
        check_vessel(V, params)
        refused = False
    except ParameterError:
        pass
    assert refused is dropped
    plant = Plant(VesselModel(V), [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.005, 'rk4', None)
    gate = OdometryGate(params)
    peak = 0.0
    for k in range(1, 1501):
        plant.advance_steps(4, (V.max_thrust_u, V.max_thrust_r))
        x, y, psi, u, v, r = (float(c) for c in plant.state)
        peak = max(peak, abs(r))
        try:
            gate.check(NedState(x, y, psi, u, v, r), 0.02 * k)
        except Exception:  # noqa: BLE001 - counted by the gate
            pass
    assert (gate.dropped > 0) is dropped, gate.last_reason
    assert 10.0 < peak <= YAW_RATE_MARGIN * top_yaw_rate(V)

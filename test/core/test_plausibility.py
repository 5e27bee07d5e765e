"""Physical plausibility gates on odometry (issue 10, B): a position out of bounds, a speed
beyond the vessel's, a jump the vessel cannot make between two stamps is dropped, counted with
its rule, never used, and the controller keeps running on the good odometry."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from los_mpc_guidance.core.controller import ControllerSettings, GuidanceController
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import GuidanceParams, StraightPath
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.plausibility import OdometryGate, PlausibilityParams
from los_mpc_guidance.core.simulation import SimConfig, simulate
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.errors import InputError, ParameterError

MODEL = VesselModel()
GUIDANCE = GuidanceParams()
SSET = StabilitySet(MODEL, GUIDANCE.u_d, StabilityParams())


def state(y: float = 4.0, x: float = 0.0, u: float = 0.2, v: float = 0.0,
          r: float = 0.0) -> NedState:
    """``y`` m to starboard of the path along north, heading along it."""
    return NedState(x=x, y=y, psi=0.0, u=u, v=v, r=r)


@pytest.mark.parametrize('bad, rule', [
    (state(x=1e3 + 1e5), 'position'),  # beyond max_position = 1e5 m
    (state(y=1e12), 'position'),
    (state(y=1e155), 'position'),
    (state(x=-1e308), 'position'),
    (state(u=5.0), 'speed'),
    (state(u=2.5, v=-2.5), 'speed'),  # each below 3 m/s, together 3.5 m/s
    (state(v=1e155), 'speed'),
    (state(r=-16.0), 'yaw_rate'),  # beyond max_yaw_rate = 15 rad/s
])
def test_out_of_bounds_odometry_is_dropped_naming_the_rule(bad: NedState, rule: str) -> None:
    gate = OdometryGate()
    with pytest.raises(InputError, match=rf'implausible odometry \({rule}\)'):
        gate.check(bad, 0.0)
    assert gate.dropped == 1 and gate.by_rule[rule] == 1 and rule in gate.last_reason
    gate.check(state(), 0.0)  # a dropped fix is not the jump reference
    assert gate.anchors == 1


def test_jump_bound_follows_the_top_speed_and_the_stamp_difference() -> None:
    p = PlausibilityParams(max_speed=3.0, jump_tolerance=1.0)
    gate = OdometryGate(p)
    gate.check(state(x=0.0), 0.0)
    with pytest.raises(InputError, match=r'\(jump\): moved 1000 m in 0\.02 s'):
        gate.check(state(x=1000.0), 0.02)
    gate.check(state(x=1.05), 0.02)  # within 3 m/s * 0.02 s + 1 m
    with pytest.raises(InputError, match='jump'):
        gate.check(state(x=1.05 + 3.0 * 1.0 + 1.0 + 0.01), 1.02)  # just beyond, 1 s later
    gate.check(state(x=1.05 + 3.0 * 1.0 + 1.0 - 0.01), 1.02)  # just inside
    assert gate.by_rule['jump'] == 2 and gate.dropped == 2


def test_a_relocated_source_is_picked_up_after_jump_reset() -> None:
    gate = OdometryGate(PlausibilityParams(jump_reset=5.0))
    gate.check(state(x=0.0), 0.0)
    t = 0.0
    while t < 5.0:  # the source moved 1 km: every fix is a jump until the reference ages out
        t += 0.5
        with pytest.raises(InputError, match='jump'):
            gate.check(state(x=1000.0), t)
    gate.check(state(x=1000.0), 5.5)  # no reference younger than jump_reset: a new anchor
    assert gate.anchors == 2
    gate.check(state(x=1000.01), 5.52)
    gate.forget()  # a new time base: no reference at all
    gate.check(state(x=-50.0), 0.0)
    assert gate.anchors == 3


@pytest.mark.parametrize('field, value', [
    ('max_position', 0.0), ('max_speed', -1.0), ('max_yaw_rate', math.inf),
    ('jump_tolerance', math.nan), ('jump_reset', True), ('max_position', 1e200),
])
def test_parameters_are_validated_naming_the_parameter(field: str, value: object) -> None:
    with pytest.raises(ParameterError, match=rf'plausibility\.{field} = '):
        PlausibilityParams(**{field: value})  # type: ignore[arg-type]


@pytest.mark.parametrize('bad', [state(x=1000.0), state(y=1e12), state(y=1e155)])
def test_controller_drops_implausible_odometry_and_keeps_running(bad: NedState) -> None:
    """Odometry that jumped 1 km, or lies at 1e12 m or 1e155 m, interleaved with good odometry
    at 50 Hz: each bad fix is dropped and counted, no command is ever computed from it, and the
    controller keeps commanding from the good fixes."""
    ctl = GuidanceController(MODEL, GUIDANCE, SSET, StraightPath(), 6.0, ControllerSettings())
    ctl.on_mu(-0.1, 0.0)
    ys = []
    for k in range(100):
        t = 0.02 * k
        ctl.on_odometry(state(y=4.0 - 0.001 * k), t)
        if k % 3 == 1:
            with pytest.raises(InputError, match='implausible odometry'):
                ctl.on_odometry(bad, t + 0.001)
        out = ctl.step(t + 0.002)
        assert out is not None and out.commanded
        assert out.odom_stamp == t  # always the good fix
        ys.append(out.cross_track)
    assert ctl.status.odom_implausible == 33
    assert ys == pytest.approx([4.0 - 0.001 * k for k in range(100)])
    assert ctl.gate is not None and ctl.gate.dropped == 33
    assert 3.2 <= ctl.delta < 6.0  # mu applied throughout


def test_headless_runs_pass_the_gate_untouched() -> None:
    """The paper's scenario, a heading 170 deg off and a current: no fix is implausible."""
    for cfg in (SimConfig(duration=20.0), SimConfig(duration=20.0, y0=-20.0, psi_rel0=3.0),
                SimConfig(duration=20.0, current_ned=(0.05, -0.05))):
        r = simulate(cfg)
        assert all(math.isfinite(y) for y in r.cross_track)
        assert abs(r.cross_track[-1]) < abs(r.cross_track[0])


FLOATS = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(fixes=st.lists(st.tuples(st.builds(NedState, x=FLOATS, y=FLOATS, psi=FLOATS, u=FLOATS,
                                          v=FLOATS, r=FLOATS), FLOATS), min_size=1,
                      max_size=10))
def test_gate_accepts_within_its_bounds_or_names_the_rule(
        fixes: list[tuple[NedState, float]]) -> None:
    """Any finite fixes (1e308, subnormals, ...): accepted only inside the bounds, otherwise an
    InputError naming a rule; the counters add up."""
    gate = OdometryGate()
    p = gate.params
    for s, t in fixes:
        try:
            gate.check(s, t)
        except InputError as err:
            assert any(f'({rule})' in str(err) for rule in OdometryGate.RULES)
            continue
        assert abs(s.x) <= p.max_position and abs(s.y) <= p.max_position
        assert math.hypot(s.u, s.v) <= p.max_speed and abs(s.r) <= p.max_yaw_rate
    assert gate.dropped == sum(gate.by_rule.values())

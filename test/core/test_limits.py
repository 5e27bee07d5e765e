"""Actuator limits and the hard invariants (issue 10, C): the autopilot saturates what it
commands and the plant what it applies, both count it; |mu| <= Delta_bar and Delta in
[Delta1, Delta2] hold at every step also in paper-faithful mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from los_mpc_guidance.core.controller import ControllerSettings, GuidanceController
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import Autopilot, GuidanceParams, StraightPath
from los_mpc_guidance.core.model import VesselModel, VesselParams
from los_mpc_guidance.core.plant import CommandHold, Plant
from los_mpc_guidance.core.simulation import SimConfig, simulate
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.errors import InputError, ParameterError

GUIDANCE = GuidanceParams()
STATE = NedState(x=0.0, y=4.0, psi=0.0, u=0.2, v=0.0, r=0.0)  # 4 m to starboard


def controller(vessel: VesselParams = VesselParams(), **settings: object) -> GuidanceController:
    model = VesselModel(vessel)
    return GuidanceController(model, GUIDANCE, StabilitySet(model, GUIDANCE.u_d,
                                                            StabilityParams()),
                              StraightPath(), 6.0, ControllerSettings(**settings))


@pytest.mark.parametrize('name, value', [('max_thrust_u', 0.0), ('max_thrust_r', -1.0),
                                         ('max_thrust_u', math.inf)])
def test_limits_are_validated_naming_the_parameter(name: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf'vessel\.{name} = '):
        VesselParams(**{name: value})


def test_paper_experiment_is_inside_the_default_limits() -> None:
    """The defaults do not change the paper's results: its commands stay below them."""
    r = simulate(SimConfig(duration=100.0))
    p = VesselParams()
    assert np.max(np.abs(r.thrust_u)) < p.max_thrust_u
    assert 17.0 < np.max(np.abs(r.thrust_r)) < p.max_thrust_r


def test_controller_saturates_and_counts() -> None:
    ctl = controller(VesselParams(max_thrust_u=0.1, max_thrust_r=0.5))
    raw = Autopilot(ctl.autopilot.model, GUIDANCE).compute(4.0, 0.0, 0.2, 0.0, 0.0, 6.0, 0.0)
    assert abs(raw.thrust_r) > 0.5 and raw.thrust_u > 0.1
    ctl.on_odometry(STATE, 0.0)
    out = ctl.step(0.0)
    assert out is not None and out.saturated
    assert (out.thrust_u, out.thrust_r) == (0.1, -0.5)
    assert ctl.status.thrust_saturated == 1
    assert any('actuator limits bite' in e for e in ctl.status.take_events())
    unlimited = controller()
    unlimited.on_odometry(STATE, 0.0)
    free = unlimited.step(0.0)
    assert free is not None and not free.saturated
    assert (free.thrust_u, free.thrust_r) == (raw.thrust_u, raw.thrust_r)
    assert unlimited.status.thrust_saturated == 0


def test_plant_saturates_what_it_applies_and_counts() -> None:
    model = VesselModel(VesselParams(max_thrust_u=2.0, max_thrust_r=1.0))
    a = Plant(model, [0.0, 0.0, 0.0, 0.2, 0.0, 0.0])
    b = Plant(model, [0.0, 0.0, 0.0, 0.2, 0.0, 0.0])
    a.advance(0.1, (100.0, -50.0))
    b.advance(0.1, (2.0, -1.0))
    assert np.array_equal(a.state, b.state)
    assert a.saturated == 1 and b.saturated == 0
    with pytest.raises(InputError, match='must be finite'):
        a.advance(0.1, (math.nan, 0.0))
    hold = CommandHold(0.5, limits=(2.0, 1.0))
    hold.put('surge', 3.0, 0.0)
    hold.put('rudder', -0.5, 0.0)
    assert hold.thrust(0.1)[0] == (2.0, -0.5) and hold.saturated == 1
    with pytest.raises(ParameterError, match='limits'):
        CommandHold(0.5, limits=(0.0, 1.0))


@pytest.mark.parametrize('clamp', [True, False])
def test_mu_and_delta_stay_in_their_boxes_in_both_modes(clamp: bool) -> None:
    """A planner gone wild (mu = +-50 m/s, five times Delta_bar): in both modes every applied mu
    has |mu| <= Delta_bar and Delta stays in [Delta1, Delta2]; paper-faithful mode relaxes only
    the admissible-interval clamp."""
    ctl = controller(clamp_per_step=clamp, period=0.02)
    p = StabilityParams()
    for k in range(200):
        t = 0.02 * k
        ctl.on_mu(50.0 if (k // 50) % 2 == 0 else -50.0, t)
        ctl.on_odometry(STATE, t)
        out = ctl.step(t)
        assert out is not None
        assert abs(out.mu_applied) <= p.delta_bar
        assert p.delta1 <= out.delta <= p.delta2
    assert ctl.status.clamped_steps == 200
    if not clamp:
        assert ctl.status.delta_clamped > 0  # the box bit: Delta + period mu left it
        assert ctl.violations_at_steps > 0   # the interval is not enforced
    else:
        assert ctl.violations_at_steps == 0

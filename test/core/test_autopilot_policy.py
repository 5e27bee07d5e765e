"""The autopilot node's decisions, without ROS (core/autopilot_policy.py): the mu record's
decoding, the published Delta, the LOS point, the timer's steps, the lockstep wait for mu,
the LOS-point divider and the status."""

from __future__ import annotations

import math

import pytest

from los_mpc_guidance.core import autopilot_policy as policy
from los_mpc_guidance.core.controller import ControllerSettings, ControlOutput, GuidanceController
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import GuidanceParams, StraightPath
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.stability import DeltaIntegrator, StabilityParams, StabilitySet

MODEL = VesselModel()
GUIDANCE = GuidanceParams()
SSET = StabilitySet(MODEL, GUIDANCE.u_d, StabilityParams())


def _out(delta: float, mu: float, **kw: object) -> ControlOutput:
    fields: dict[str, object] = dict(stamp=1.0, thrust_u=0.0, thrust_r=0.0, delta=delta,
                                     mu_applied=mu, mu_commanded=mu, cross_track=0.0,
                                     commanded=True, odom_stamp=1.0)
    return ControlOutput(**{**fields, **kw})  # type: ignore[arg-type]


@pytest.mark.parametrize('data', [[], [1.0], [1.0, 0.5, 0.0, 0.0, -1.0], [1.0, 0.5, 0, 0, 1.5],
                                  [1.0, 0.5, 0.0, 0.0, math.nan], [1.0, 0.5, 0, 0, math.inf]])
def test_a_short_record_or_a_leg_that_is_no_index_is_dropped(data: list[float]) -> None:
    assert policy.decode_mu_stamped(data) is None


def test_the_mu_record_gives_stamp_mu_and_leg() -> None:
    assert policy.decode_mu_stamped([2.5, -0.3]) == policy.MuSample(2.5, -0.3, None)
    assert policy.decode_mu_stamped([2.5, -0.3, 0.0, 0.0, 3.0]) == policy.MuSample(2.5, -0.3, 3)


def test_the_published_delta_is_the_integrators_next_delta() -> None:
    integ = DeltaIntegrator(SSET, 6.0)
    integ.advance(0.02, -0.7)
    assert policy.delta_after(_out(6.0, -0.7), 0.02) == integ.delta  # bit for bit


def test_the_los_point_lies_delta_ahead_of_the_projection() -> None:
    north = StraightPath()   # along north from (0, 0)
    assert policy.los_point(north, 10.0, 3.0, 5.0) == pytest.approx((15.0, 0.0))
    east = StraightPath(x0=1.0, y0=2.0, course=math.pi / 2)
    assert policy.los_point(east, 7.0, 12.0, 4.0) == pytest.approx((1.0, 16.0))


@pytest.mark.parametrize('trigger, lockstep, odom, now, steps', [
    ('timer', False, None, 1.0, True), ('timer', False, 0.99, 1.0, True),
    ('odom', False, 0.9, 1.0, False),   # fresh odometry drives the steps
    ('odom', False, 0.2, 1.0, True),    # stale: the timer steps (zero commands)
    ('odom', False, None, 1.0, True),
    ('odom', True, 0.2, 1.0, False),    # lockstep: the plant holds time until this node answers
    ('odom', True, None, 1.0, True),
])
def test_the_timer_steps_only_when_odometry_does_not(trigger: str, lockstep: bool,
                                                     odom: float | None, now: float,
                                                     steps: bool) -> None:
    assert policy.timer_steps(trigger, lockstep, odom, now, 0.5) is steps


def test_the_wait_ends_with_its_mu_or_a_newer_odometry() -> None:
    wait = policy.CommandWait()
    assert not wait.release(1.0)          # nothing waits
    wait.hold(1.0)
    wait.on_odometry(1.0)                 # the same step's odometry again: still waiting
    assert not wait.release(0.8)          # another instant's mu does not release it
    assert wait.release(1.0) and wait.stamp is None
    wait.hold(2.0)
    wait.on_odometry(2.02)                # a newer step: the wait is dropped
    assert wait.stamp is None and not wait.release(2.0)


@pytest.mark.parametrize('lockstep, planner, due, switched, waits', [
    (True, True, True, False, True), (True, True, False, True, True),
    (True, True, False, False, False), (True, False, True, True, False),
    (False, True, True, True, False)])
def test_commands_wait_at_planner_instants_and_leg_switches(lockstep: bool, planner: bool,
                                                          due: bool, switched: bool,
                                                          waits: bool) -> None:
    assert policy.waits_for_mu(lockstep, planner, due, switched) is waits


def test_every_nth_is_true_at_the_first_of_each_n() -> None:
    every = policy.EveryNth.for_rates(50.0, 10.0)
    assert [every() for _ in range(11)] == [True] + [False] * 4 + [True] + [False] * 4 + [True]
    always = policy.EveryNth.for_rates(50.0, 100.0)
    assert all(always() for _ in range(3))


def test_setpoints_need_a_commanded_step_with_a_finite_reference() -> None:
    assert policy.setpoints_usable(_out(6.0, 0.0, psi_d=0.1, psi_d_dot=0.0))
    assert not policy.setpoints_usable(_out(6.0, 0.0))  # NaN reference
    assert not policy.setpoints_usable(_out(6.0, 0.0, psi_d=0.1, psi_d_dot=0.0, commanded=False))


def test_status_due_after_the_period_and_at_a_clock_jump_back() -> None:
    assert policy.status_due(1.0, -math.inf, 1.0)
    assert not policy.status_due(1.5, 1.0, 1.0)
    assert policy.status_due(2.0, 1.0, 1.0)
    assert policy.status_due(0.5, 1.0, 1.0)   # the clock went back


def test_status_names_problems_and_carries_the_counts() -> None:
    ctl = GuidanceController(MODEL, GUIDANCE, SSET, StraightPath(), 6.0, ControllerSettings())
    counts = policy.AutopilotCounts()
    problems, values = policy.status(ctl, counts, 1)
    assert problems == ['no good odometry: zero commands']
    counts.dropped('stale')
    counts.rejected('a route of one point')
    ctl.on_odometry(NedState(x=0.0, y=1.0, psi=0.0, u=0.2, v=0.0, r=0.0), 0.0)
    ctl.step(0.0)
    problems, values = policy.status(ctl, counts, 3)
    assert problems == ['route rejected: a route of one point']
    v = dict(values)
    assert (v['odom_dropped'], v['last_odom_drop'], v['route_rejected'], v['legs']) == (
        1, 'stale', 1, 3)
    counts.accepted()
    assert policy.status(ctl, counts, 3)[0] == [] and counts.route_accepted == 1


def test_the_state_record_follows_the_contract_layout() -> None:
    from los_mpc_guidance import contract
    ctl = GuidanceController(MODEL, GUIDANCE, SSET, StraightPath(x0=1.0, course=0.5), 6.0,
                             ControllerSettings())
    ctl.on_odometry(NedState(x=0.0, y=1.0, psi=0.0, u=0.2, v=0.0, r=0.0), 0.0)
    snap = ctl.advance(0.0)
    assert snap is not None
    rec = policy.state_record(snap, ctl.path)
    fields = dict(zip(contract.LAYOUTS[contract.GUIDANCE_STATE], rec))
    assert fields['stamp_s'] == 0.0 and fields['delta_m'] == 6.0
    assert len(rec) == len(contract.LAYOUTS[contract.GUIDANCE_STATE])
    assert policy.shown_route(None, ctl.path, 100.0) == [ctl.path.point(0.0),
                                                         ctl.path.point(100.0)]

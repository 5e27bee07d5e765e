"""The planner node's tick policy (core/tick_policy.py), without ROS: what is answered, once,
on the grid or at a switch, a refused step's mu = 0, the clock-jump rule, the busy rule, and the
guidance/tick record's layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from los_mpc_guidance import contract as c
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import GuidanceParams, StraightPath
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.mpc import MpcStatus
from los_mpc_guidance.core.planner import Planner, zero_result
from los_mpc_guidance.core.plausibility import OdometryGate, PlausibilityParams
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.core.tick_policy import (FreeTick, PlannerSettings, TickDecision,
                                               TickPolicy, decode_state, tick_level,
                                               tick_record)
from los_mpc_guidance.errors import ParameterError

PATH = StraightPath(0.0, 0.0, 0.0)
GUIDANCE = GuidanceParams()


def _policy(lockstep: bool, **kw: object) -> TickPolicy:
    st = StabilitySet(VesselModel(), GUIDANCE.u_d, StabilityParams())
    planner = Planner(st, PATH, 1.0, 13, guidance=GUIDANCE)
    return TickPolicy(planner, PATH, GUIDANCE, 1.0, 13, lockstep=lockstep,
                      gate=OdometryGate(PlausibilityParams()), **kw)  # type: ignore[arg-type]


def _odom(t: float) -> tuple[NedState, float]:
    return NedState(0.0, 4.0, 0.0, 0.2, 0.0, 0.0), t


def _state(t: float, leg: int = 0, switched: bool = False) -> list[float]:
    return [t, 6.0, 0.0, 4.0, float(leg), 1.0 if switched else 0.0, 0.0, 0.0, 0.0, 0.0]


def test_lockstep_answers_a_grid_stamp_once_when_both_inputs_carry_it() -> None:
    reconfigured: list[int] = []
    p = _policy(True, before_tick=lambda: reconfigured.append(1))
    assert p.on_odom(_odom(2.0)) is None  # guidance/state of that stamp not there yet
    d = p.on_state(_state(2.0))
    assert isinstance(d, TickDecision) and d.result is None and d.request is not None
    assert d.stamp == 2.0 and d.request.tick == 1 and reconfigured == [1]
    # the same stamp again (a duplicate): not answered twice
    assert p.on_state(_state(2.0)) is None and p.on_odom(_odom(2.0)) is None
    # off the grid, no switch: not a planner instant
    p.on_odom(_odom(2.02))
    assert p.on_state(_state(2.02)) is None
    # off the grid with a leg switch: answered, counted as a switch tick
    p.on_odom(_odom(2.04))
    d = p.on_state(_state(2.04, leg=1, switched=True))
    assert isinstance(d, TickDecision) and d.request is not None and d.request.leg == 1
    assert p.switch_ticks == 1 and p.ticks == 2


def test_lockstep_refused_odometry_is_answered_with_zero_once() -> None:
    p = _policy(True)
    assert p.on_odom_dropped(3.0, 'zero quaternion') is None  # its state not there yet
    d = p.on_state(_state(3.0))
    assert isinstance(d, TickDecision) and d.request is None and d.result is not None
    assert d.result.mu == 0.0 and d.result.status is MpcStatus.FALLBACK_ZERO
    assert d.level == 'error' and 'zero quaternion' in d.log and 't = 3.00 s' in d.log
    assert p.refused_steps == 1 and p.fallbacks == 1 and p.odom_dropped == 1
    assert p.on_odom_dropped(3.0, 'zero quaternion') is None  # answered once
    assert p.refused_steps == 1
    # a refused off-grid step is not a planner instant
    p.on_odom_dropped(3.02, 'x')
    assert p.on_state(_state(3.02)) is None and p.refused_steps == 1


def test_free_running_first_state_and_new_leg_ask_for_a_tick() -> None:
    p = _policy(False)
    assert p.on_odom(_odom(0.0)) is None
    assert p.on_state(_state(0.0)) == FreeTick(False)  # the first odometry and Delta
    d = p.free_tick(0.0, False, lambda: None)
    assert d.result is None and d.request is not None
    assert p.on_state(_state(0.1)) is None  # same leg, ticks > 0: wait for the timer
    assert p.on_state(_state(0.2, leg=1, switched=True)) == FreeTick(True)
    assert p.switch_ticks == 1
    off = _policy(False, tick_on_first_state=False)
    off.on_odom(_odom(0.0))
    assert off.on_state(_state(0.0)) is None


def test_free_running_clock_jump_forgets_the_inputs_and_the_gate() -> None:
    p = _policy(False)
    assert p.gate is not None
    p.on_odom(_odom(10.0))
    p.on_state(_state(10.0))
    p.gate.check(NedState(0.0, 4.0, 0.0, 0.2, 0.0, 0.0), 10.0)
    assert p.gate._ref is not None  # noqa: SLF001
    assert p.free_tick(10.0, False, lambda: None).result is None
    d = p.free_tick(1.0, False, lambda: None)  # the clock went back
    assert d.clock_jumped and p.odom is None and p.snap is None
    assert p.gate._ref is None  # noqa: SLF001 - the jump reference is gone
    assert d.result is not None and d.result.message == 'no fresh odometry'
    assert d.request is None and p.fallbacks == 1 and 'publishing mu = 0' in d.log
    # a switch tick does not move the grid's last tick time
    p.on_odom(_odom(1.5))
    p.on_state(_state(1.5))
    p.free_tick(1.5, True, lambda: None)
    assert p.last_tick_time == 1.0


def test_free_running_busy_solver_answers_zero_and_counts_it() -> None:
    p = _policy(False)
    p.on_odom(_odom(1.0))
    p.on_state(_state(1.0))
    first = p.free_tick(1.0, False, lambda: None)
    assert first.request is not None
    d = p.free_tick(2.0, False, lambda: first.request)
    assert d.request is not None and d.result is not None and d.result.message == 'solver busy'
    assert not d.count and (p.busy_ticks, p.fallbacks, p.deadline_misses) == (1, 1, 1)
    assert f'tick {d.request.tick}' in d.log and f'(tick {first.request.tick})' in d.log
    # leaving, it is not counted again; a solved fallback with a request is
    assert p.published(d.request, d.result, d.count) == d.request.tick and p.fallbacks == 1
    p.published(d.request, d.result, True)
    assert p.fallbacks == 2 and p.last_status == 'fallback_zero'


def test_guidance_state_decoding() -> None:
    assert decode_state([1.0, 6.0]) is None
    assert decode_state([1.0, math.nan, 0.0, 4.0]) is None
    snap, line = decode_state([1.0, 6.0, 0.1, 4.0])  # type: ignore[misc]
    assert line is None and (snap.stamp, snap.delta, snap.mu_prev) == (1.0, 6.0, 0.1)
    full = [1.0, 6.0, 0.1, 4.0, 2.0, 1.0, 0.5, 3.0, 4.0, 0.7]
    snap, line = decode_state(full)  # type: ignore[misc]
    assert (snap.leg, snap.switched, snap.y_int) == (2, True, 0.5)
    assert line == StraightPath(3.0, 4.0, 0.7)
    p = _policy(False)
    assert p.on_state([1.0, 6.0, 0.0, 4.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0]) is None  # leg 1.5
    assert p.on_state([1.0, 6.0, 0.0, 4.0, 1.0, 0.0, 0.0, 1e200, 0.0, 0.0]) is None
    assert p.state_dropped == 2 and p.snap is None


def test_tick_record_layout_and_status_codes() -> None:
    assert c.TICK_STATUS == tuple(s.value for s in MpcStatus)
    assert c.TICK in c.RECORDED and c.TYPES[c.TICK] == 'std_msgs/msg/Float64MultiArray'
    res = zero_result(6.0, 13, 'solver busy', solve_time_s=0.002, iterations=-1,
                      deadline_hit=True)
    rec = tick_record(4.0, res, -0.1, 0.2)
    assert len(rec) == len(c.LAYOUTS[c.TICK])
    row = dict(zip(c.LAYOUTS[c.TICK], rec))
    assert row == {'stamp_s': 4.0, 'status': 2.0, 'solve_time_s': 0.002, 'iterations': -1.0,
                   'mu_mps': 0.0, 'low_mps': -0.1, 'high_mps': 0.2, 'deadline_hit': 1.0}
    assert c.tick_status_name(row['status']) == 'fallback_zero'
    assert c.tick_status_name(7.0) == '' and c.tick_status_name(math.nan) == ''
    with pytest.raises(ValueError, match='must be one of'):
        c.tick_status_code('fast')
    assert tick_level(res, False) == 'warn' and tick_level(res, True) == 'error'


def test_planner_settings_name_the_backend_rule() -> None:
    assert PlannerSettings().mpc_backend == 'buffered'
    with pytest.raises(ParameterError, match=r"mpc_backend = 'fast' must be one of "
                                             r"\['buffered', 'reference'\]"):
        PlannerSettings(mpc_backend='fast')
    with pytest.raises(ParameterError, match='deadline = -1.0 must be a finite number > 0'):
        PlannerSettings(deadline=-1.0)
    assert np.isfinite(PlannerSettings().deadline)

"""Parameters: declared from the core dataclasses, loaded from config/guidance.yaml, bad values
refused at start-up naming the rule, live changes validated the same way."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from los_mpc_guidance.core.guidance import GuidanceParams
from los_mpc_guidance.core.model import VesselParams
from los_mpc_guidance.core.mpc import MpcParams
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
FILE_ARGS = ['--ros-args', '--params-file', str(CONFIG)]


def test_config_file_loads_into_every_node(ros_context: Context) -> None:
    nodes = [cls(context=ros_context, cli_args=FILE_ARGS)
             for cls in (VesselPlant, AutopilotNode, MpcPlanner)]
    try:
        plant, ap, planner = nodes
        assert plant.get_parameter('initial.y').value == -4.0
        assert plant.get_parameter('dt').value == 0.005
        assert ap.get_parameter('delta0').value == 6.0
        assert ap.get_parameter('stability.delta1').value == 3.2
        assert planner.get_parameter('mpc.horizon').value == 13
        assert planner.get_parameter('deadline').value == 0.5
        # the scenario starts 4 m to starboard: the plant's NED state is (0, -4 east ... )
        x, y = plant.state_ned()[:2]
        assert (x, y) == (-4.0, 0.0)  # NED: 4 m south of the path along east
    finally:
        for n in nodes:
            n.destroy_node()


def test_every_dataclass_field_is_a_parameter_with_its_default(ros_context: Context) -> None:
    node = MpcPlanner(context=ros_context)
    try:
        for prefix, cls in (('vessel', VesselParams), ('guidance', GuidanceParams),
                            ('mpc', MpcParams)):
            for f in dataclasses.fields(cls):
                p = node.get_parameter(f'{prefix}.{f.name}')
                assert p.value == f.default, f'{prefix}.{f.name}'
        desc = node.describe_parameters(['stability.alpha', 'mpc.sample_time'])
        assert desc[0].floating_point_range[0].to_value == 1.0
        assert 'alpha' in desc[0].description
        assert desc[1].read_only and 's' in desc[1].description
    finally:
        node.destroy_node()


@pytest.mark.parametrize('cls, overrides, match', [
    (AutopilotNode, [('stability.delta1', 3.0)], r'stability\.delta1 = 3\.0 breaks Theorem 1: '
                                                 r'Delta1 must exceed 2 X_d / Y_d = 3\.09'),
    (AutopilotNode, [('stability.delta2', 3.2)], r'Delta2 must exceed'),
    (AutopilotNode, [('stability.alpha', 1.5)], r'stability\.alpha is outside its range'),
    (AutopilotNode, [('guidance.u_d', 0.0)], r'guidance\.u_d = 0\.0 must be a finite number > 0'),
    (AutopilotNode, [('vessel.d23', -20.0)], r'Assumption 1 needs X\(u_d\) < 0'),
    (AutopilotNode, [('delta0', 12.0)], r'delta0 = 12\.0 must lie in \[stability\.delta1'),
    (AutopilotNode, [('mu_timeout', -1.0)], r'mu_timeout is outside its range'),
    (AutopilotNode, [('control_rate', 50)], r'control_rate must be of type double'),
    (MpcPlanner, [('deadline', 1.5)], r'deadline = 1\.5 s must be shorter than'),
    (AutopilotNode, [('plausibility.max_speed', 1.0)],
     r"plausibility\.max_speed = 1\.0 m/s is below the vessel's top speed vessel\.max_thrust_u "
     r'/ vessel\.d11 = 2\.778 m/s'),
    (MpcPlanner, [('plausibility.jump_reset', 0.0)], r'plausibility\.jump_reset = 0\.0 must be '
                                                     r'a finite number > 0'),
    (AutopilotNode, [('vessel.max_thrust_r', 0.0)], r'vessel\.max_thrust_r = 0\.0 must be > 0'),
    (MpcPlanner, [('mpc.substep', 0.3)], r'mpc\.substep = 0\.3 must divide'),
    (VesselPlant, [('odom_rate', 30.0)], r'whole number of integration steps'),
    (VesselPlant, [('real_time_factor', 5.0)], r'needs publish_clock: true'),
])
def test_bad_parameters_refuse_start_naming_the_rule(ros_context: Context, cls: type,
                                                     overrides: list[tuple[str, object]],
                                                     match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        cls(context=ros_context,
            parameter_overrides=[Parameter(n, value=v) for n, v in overrides])


def test_live_changes_are_validated_like_start_up(ros_context: Context) -> None:
    node = AutopilotNode(context=ros_context, cli_args=FILE_ARGS)
    try:
        res = node.set_parameters([Parameter('stability.delta1', value=3.0)])[0]
        assert not res.successful
        assert 'Theorem 1' in res.reason and '3.09' in res.reason
        assert node.get_parameter('stability.delta1').value == 3.2  # unchanged
        # the current Delta (6) must stay inside the new bounds
        res = node.set_parameters_atomically([Parameter('stability.delta1', value=7.0),
                                              Parameter('stability.delta2', value=9.0)])
        assert not res.successful and 'current Delta' in res.reason
        res = node.set_parameters([Parameter('control_rate', value=10.0)])[0]
        assert not res.successful and 'read-only' in res.reason.lower()
        # a valid change is accepted and applied
        res = node.set_parameters([Parameter('guidance.k_psi', value=8.0)])[0]
        assert res.successful, res.reason
        assert node._params.config.guidance.k_psi == 8.0  # noqa: SLF001
        assert node._params.generation == 1  # noqa: SLF001
    finally:
        node.destroy_node()


def test_mode_and_test_knobs_are_read_only_at_run_time(ros_context: Context) -> None:
    """clamp_per_step (the mode of a run) and test.* (test-only slowness) can be set at start
    but not changed live: the set is refused with the reason, the value is unchanged."""
    ap = AutopilotNode(context=ros_context, cli_args=FILE_ARGS,
                       parameter_overrides=[Parameter('clamp_per_step', value=False)])
    planner = MpcPlanner(context=ros_context, cli_args=FILE_ARGS)
    try:
        assert ap.get_parameter('clamp_per_step').value is False  # settable at start
        res = ap.set_parameters([Parameter('clamp_per_step', value=True)])[0]
        assert not res.successful and 'read-only' in res.reason.lower()
        assert 'clamp_per_step' in res.reason
        assert ap.get_parameter('clamp_per_step').value is False
        assert ap._ctl.settings.clamp_per_step is False  # noqa: SLF001
        res = planner.set_parameters([Parameter('test.solve_delay_s', value=0.5)])[0]
        assert not res.successful and 'read-only' in res.reason.lower()
        assert planner.get_parameter('test.solve_delay_s').value == 0.0
    finally:
        ap.destroy_node()
        planner.destroy_node()


@pytest.mark.parametrize('param, value, logged', [
    ('clamp_per_step', False, r'clamp_per_step = False: clamp_per_step is read-only'),
    ('mu_timeout', -1.0, r'mu_timeout = -1\.0 is outside its range \[0\.0, 3600\.0\]'),
    ('guidance.k_psi', 8, r'guidance\.k_psi = 8 has type integer, expected double'),
    ('stability.delta1', 3.0, r'stability\.delta1 = 3\.0 breaks Theorem 1'),
])
def test_every_refused_change_is_logged_with_its_reason(ros_context: Context,
                                                        capfd: pytest.CaptureFixture[str],
                                                        param: str, value: object,
                                                        logged: str) -> None:
    """rclpy's own refusals (read-only, range, type) and the rules' (Theorem 1) are all logged:
    one warning 'rejected parameter change: <reason>'."""
    node = AutopilotNode(context=ros_context, cli_args=FILE_ARGS)
    try:
        capfd.readouterr()
        res = node.set_parameters([Parameter(param, value=value)])[0]
        assert not res.successful
        err = capfd.readouterr().err
        lines = [ln for ln in err.splitlines() if 'rejected parameter change' in ln]
        assert len(lines) == 1 and re.search(logged, lines[0]), err
        assert node._params.refused == 1 and re.search(logged, node._params.last_refusal)  # noqa: SLF001
        ok = node.set_parameters([Parameter('guidance.k_psi', value=8.0)])[0]
        assert ok.successful and node._params.refused == 1  # noqa: SLF001
        assert 'rejected' not in capfd.readouterr().err
    finally:
        node.destroy_node()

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
from los_mpc_guidance.nodes.mcap_recorder import McapRecorder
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
    # physical ranges (docs/parameters.md)
    (VesselPlant, [('initial.u', 1.0e200)], r'initial\.u, initial\.v = \(1e\+200, 0\.0\) m/s: '
                                            r'the speed .* at most plausibility\.max_speed'),
    (VesselPlant, [('initial.x', 100001.0)], r'initial\.x, initial\.y = \(100001\.0, -4\.0\) m '
                                             r'must lie within plausibility\.max_position'),
    (VesselPlant, [('initial.r', 15.5)], r'initial\.r = 15\.5 rad/s must be at most '
                                         r'plausibility\.max_yaw_rate = 15'),
    (VesselPlant, [('initial.yaw', 7.0)], r'initial\.yaw is outside its range'),
    (VesselPlant, [('current.y', 0.3)], r'current\.x, current\.y = \(0\.0, 0\.3\) m/s: the current '
                                        r'speed 0\.3 m/s must be at most plausibility\.max_speed'),
    (VesselPlant, [('plausibility.max_yaw_rate', 11.0)],
     r'plausibility\.max_yaw_rate = 11\.0 rad/s is below 1\.05 x the top yaw rate'),
    (AutopilotNode, [('plausibility.max_yaw_rate', 5.0)],
     r'plausibility\.max_yaw_rate = 5\.0 rad/s is below 1\.05 x the top yaw rate .* '
     r'vessel\.max_thrust_r = 20\.0 N m: 10\.49 rad/s'),
    (MpcPlanner, [('path.x0', 1e308)], r'path\.x0 = 1e\+308 must be a finite number of m'),
    (MpcPlanner, [('path.y0', 100001.0)], r'path\.x0, path\.y0 = \(0\.0, 100001\.0\) m must lie '
                                          r'within plausibility\.max_position = 100000 m'),
    (AutopilotNode, [('path.course', 7.0)], r'path\.course is outside its range'),
    (AutopilotNode, [('clamp_per_step', 'false')],
     r'clamp_per_step must be a boolean, true or false \(in YAML write false, not "false"\)'),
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


def test_a_string_boolean_in_a_parameter_file_refuses_start(ros_context: Context,
                                                            tmp_path: Path) -> None:
    """``clamp_per_step: "false"`` (a string) in a --params-file after config/guidance.yaml:
    rcl keeps the earlier ``true`` without a word when a later file changes a parameter's type,
    so the node reads the files again and refuses to start naming the parameter, the file and
    the rule; the recorder's ``all`` likewise (before it creates its bag). Alone (no earlier
    value), and for a float written as an integer, the descriptor refuses it."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('autopilot:\n  ros__parameters:\n    clamp_per_step: "false"\n'
                   'mcap_recorder:\n  ros__parameters:\n    all: "false"\n')
    args = FILE_ARGS + ['--params-file', str(bad)]
    with pytest.raises(ParameterError, match=rf"^clamp_per_step = 'false' in {bad} must be a "
                                             r'boolean, true or false \(in YAML write false, '
                                             r'not "false"\) \(the file gives it type string\)'):
        AutopilotNode(context=ros_context, cli_args=args)
    with pytest.raises(ParameterError, match=r'^clamp_per_step must be a boolean, true or false'):
        AutopilotNode(context=ros_context, cli_args=['--ros-args', '--params-file', str(bad)])
    with pytest.raises(ParameterError,
                       match=rf"^mcap_recorder\.all must be a boolean|^all = 'false' in {bad}"):
        McapRecorder(context=ros_context, cli_args=args + ['-p', f'output_dir:={tmp_path / "b"}'])
    assert not (tmp_path / 'b').exists()  # refused before the bag is created
    ints = tmp_path / 'int.yaml'
    ints.write_text('autopilot:\n  ros__parameters:\n    delta0: 7\n')
    with pytest.raises(ParameterError, match=r'^delta0 must be of type double \(e\.g\. 6\.0; '
                                             r'write 10\.0, not 10'):
        AutopilotNode(context=ros_context, cli_args=FILE_ARGS + ['--params-file', str(ints)])


def _make(cls: type, ctx: Context, tmp: Path, params: list[Parameter]) -> object:
    if cls is McapRecorder:
        params = params + [Parameter('output_dir', value=str(tmp / 'bag'))]
        return McapRecorder(context=ctx, parameter_overrides=params)
    return cls(context=ctx, cli_args=FILE_ARGS, parameter_overrides=params)


def _close(node: object) -> None:
    if isinstance(node, McapRecorder):
        node.close()
    node.destroy_node()  # type: ignore[attr-defined]


@pytest.mark.parametrize('cls', [VesselPlant, AutopilotNode, MpcPlanner, McapRecorder])
@pytest.mark.parametrize('start', [False, True])
def test_use_sim_time_is_read_only_once_a_node_runs(ros_context: Context, tmp_path: Path,
                                                    capfd: pytest.CaptureFixture[str],
                                                    cls: type, start: bool) -> None:
    """Set at start-up; a live change either way is refused, logged, and changes neither the
    parameter nor the node's clock (a lockstep run would stall on a node that left /clock)."""
    node = _make(cls, ros_context, tmp_path, [Parameter('use_sim_time', value=start)])
    try:
        assert node.get_parameter('use_sim_time').value is start
        assert node.get_clock().ros_time_is_active is start
        assert node.describe_parameter('use_sim_time').read_only
        capfd.readouterr()
        res = node.set_parameters([Parameter('use_sim_time', value=not start)])[0]
        assert not res.successful and 'use_sim_time' in res.reason
        assert 'read-only' in res.reason
        assert node.get_parameter('use_sim_time').value is start
        assert node.get_clock().ros_time_is_active is start
        err = capfd.readouterr().err
        lines = [ln for ln in err.splitlines() if 'rejected parameter change' in ln]
        assert len(lines) == 1, err
        assert (f'use_sim_time = {not start}: use_sim_time is read-only (the clock source of a '
                'running node is fixed') in lines[0]
        refusals = node.refusals if cls is McapRecorder else node._params.refusals  # noqa: SLF001
        assert refusals.refused == 1
    finally:
        _close(node)


@pytest.mark.parametrize('cls, param, value, logged', [
    (AutopilotNode, 'path.x0', 1e308, r'path\.x0 = 1e\+308 must be a finite number of m within '
                                      r'1e150'),
    (AutopilotNode, 'path.y0', 100001.0, r'path\.x0, path\.y0 = \(0\.0, 100001\.0\) m must lie '
                                         r'within plausibility\.max_position = 100000 m'),
    (AutopilotNode, 'path.course', 1e308, r'path\.course = 1e\+308 is outside its range '
                                          r'\[-6\.28318'),
    (MpcPlanner, 'path.course', -7.0, r'path\.course = -7\.0 is outside its range'),
    (MpcPlanner, 'plausibility.max_yaw_rate', 5.0,
     r'plausibility\.max_yaw_rate = 5\.0 rad/s is below 1\.05 x the top yaw rate'),
    (VesselPlant, 'current.x', 1e308, r'current\.x, current\.y = \(1e\+308, 0\.0\) m/s: the '
                                      r'current speed 1e\+308 m/s must be at most'),
    (VesselPlant, 'current.y', 'fast', r"current\.y = 'fast' has type string, expected double"),
    (VesselPlant, 'initial.u', 1.0e200, r'initial\.u = 1e\+200: initial\.u is read-only'),
    (McapRecorder, 'chunk_size_kb', 1_000_000_000, r'chunk_size_kb = 1000000000: chunk_size_kb '
                                                   r'is read-only'),
    (McapRecorder, 'all', 'false', r"all = 'false': all is read-only"),
])
def test_every_node_logs_every_run_time_refusal(ros_context: Context, tmp_path: Path,
                                                capfd: pytest.CaptureFixture[str], cls: type,
                                                param: str, value: object, logged: str) -> None:
    """What ``ros2 param set`` of an out-of-range, huge or string value meets on each node:
    refused (the reason in the SetParametersResult), one warning with the rule, value kept."""
    node = _make(cls, ros_context, tmp_path, [])
    try:
        before = node.get_parameter(param).value
        capfd.readouterr()
        res = node.set_parameters([Parameter(param, value=value)])[0]
        assert not res.successful and res.reason
        assert param.split('.')[-1] in res.reason
        err = capfd.readouterr().err
        lines = [ln for ln in err.splitlines() if 'rejected parameter change' in ln]
        assert len(lines) == 1 and re.search(logged, lines[0]), err
        assert node.get_parameter(param).value == before
    finally:
        _close(node)

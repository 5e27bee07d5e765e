"""``vessel.file`` on the nodes: every node takes its model, speed, gains, bounds and MPC weight
from the same vessel file, over what the parameter files say; a bad file is refused at start-up
with the rule it breaks; the plant's odometry noise (``noise.*``) is refused against the gate."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rclpy.context import Context

from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'


def _args(*extra: str) -> list[str]:
    return ['--ros-args', '--params-file', str(CONFIG), *extra]


def test_every_node_takes_the_otters_values_over_the_config_file(ros_context: Context) -> None:
    spec = load_vessel('otter')
    nodes = [cls(context=ros_context, cli_args=_args('-p', 'vessel.file:=otter'))
             for cls in (VesselPlant, AutopilotNode, MpcPlanner)]
    try:
        plant, ap, planner = nodes
        want = spec.ros_parameters()
        for node in nodes:
            got = {n: node.get_parameter(n).value for n in want if node.has_parameter(n)}
            assert got, node.get_name()
            assert got == {n: want[n] for n in got}, node.get_name()
        # config/guidance.yaml says Cybership II (m11 = 25.8, u_d = 0.2): the file wins
        assert ap.get_parameter('vessel.m11').value == 85.5
        assert ap.get_parameter('guidance.u_d').value == 1.5
        assert ap.get_parameter('delta0').value == spec.delta0
        assert planner.get_parameter('mpc.k_y').value == 0.45
        assert plant.get_parameter('plausibility.max_speed').value == 3.5
        assert plant.plant.model.params == spec.params
        # the hull marker takes the Otter's outline (otter.py's L and B), not Cybership II's
        assert (plant.get_parameter('hull.length').value,
                plant.get_parameter('hull.beam').value) == (2.0, 1.08)
        assert plant.get_parameter('vessel.file').value == 'otter'
        assert plant.describe_parameter('vessel.file').read_only
    finally:
        for n in nodes:
            n.destroy_node()


def test_without_vessel_file_the_config_file_is_used(ros_context: Context) -> None:
    node = AutopilotNode(context=ros_context, cli_args=_args())
    try:
        assert node.get_parameter('vessel.file').value == ''
        assert node.get_parameter('vessel.m11').value == 25.8
    finally:
        node.destroy_node()


def test_a_file_breaking_theorem_1_is_refused_at_start_up(ros_context: Context,
                                                          tmp_path: Path) -> None:
    doc = yaml.safe_load(load_vessel('otter').path.read_text())
    doc['stability']['delta1']['value'] = 1.4  # below 2 X_d / Y_d = 1.4277 m
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    for cls in (VesselPlant, AutopilotNode, MpcPlanner):
        with pytest.raises(ParameterError, match=r'breaks Theorem 1: Delta1 must exceed '
                                                 r'2 X_d / Y_d = 1\.4277'):
            cls(context=ros_context, cli_args=_args('-p', f'vessel.file:={bad}'))


def test_an_unknown_vessel_is_refused_naming_the_known_ones(ros_context: Context) -> None:
    with pytest.raises(ParameterError, match=r"unknown vessel 'nosuch'.*cybership2.*otter"):
        VesselPlant(context=ros_context, cli_args=_args('-p', 'vessel.file:=nosuch'))


def test_plant_noise_needs_a_jump_tolerance_it_passes(ros_context: Context) -> None:
    # config/guidance.yaml's jump_tolerance is 1 m: 0.5 m of noise needs 4 m
    with pytest.raises(ParameterError, match=r'needs plausibility.jump_tolerance >= 8 x '
                                             r'position_std = 4 m'):
        VesselPlant(context=ros_context, cli_args=_args('-p', 'noise.position_std:=0.5'))
    plant = VesselPlant(context=ros_context, cli_args=_args(
        '-p', 'noise.position_std:=0.5', '-p', 'plausibility.jump_tolerance:=4.0',
        '-p', 'noise.seed:=3'))
    try:
        assert plant.noise.params.position_std == 0.5 and plant.noise.params.seed == 3
        assert plant.describe_parameter('noise.seed').read_only
    finally:
        plant.destroy_node()

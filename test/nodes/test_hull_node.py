"""The plant's ``hull.*`` parameters and its ``visualization/hull`` publisher (in process): the
marker goes out with every n-th odometry, none with ``hull.rate`` = 0, bad values refused
naming the rule. (Over DDS, at 10 Hz of simulated time and in the bag: test_hull_in_bag.py.)"""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from los_mpc_guidance import contract as c
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
FILE_ARGS = ['--ros-args', '--params-file', str(CONFIG)]


def _count(node: VesselPlant, topic: str) -> int:
    return dict(node.out.counters()).get(c.published_key(node.resolve_topic_name(topic)), -1)


@pytest.mark.parametrize('rate, every', [(10.0, 5), (25.0, 2), (0.0, 0)])
def test_the_marker_goes_out_with_every_nth_odometry(ros_context: Context, rate: float,
                                                     every: int) -> None:
    node = VesselPlant(context=ros_context, cli_args=FILE_ARGS,
                       parameter_overrides=[Parameter('hull.rate', value=rate)])
    try:
        assert node.get_parameter('hull.length').value == 1.255
        assert node.get_parameter('hull.beam').value == 0.29
        pubs = node.get_publishers_info_by_topic('/' + c.HULL)
        assert [p.topic_type for p in pubs] == (['visualization_msgs/msg/Marker'] if every else [])
        for k in range(11):   # t = 0 .. 0.2 s at 50 Hz
            node._publish_odom(k * 0.02)  # noqa: SLF001 - what each step publishes
        assert _count(node, c.ODOM) == 11
        assert _count(node, c.HULL) == (len(range(0, 11, every)) if every else -1)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, match', [
    ('hull.length', 0.0, r'hull\.length = 0\.0 must be a finite length > 0 \(m\)'),
    ('hull.beam', -1.0, r'hull\.beam is outside its range'),
])
def test_a_bad_hull_parameter_refuses_the_start(ros_context: Context, name: str, value: float,
                                                match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        VesselPlant(context=ros_context, cli_args=FILE_ARGS,
                    parameter_overrides=[Parameter(name, value=value)])

"""Who may command (issue 10): the autopilot uses mu only from ``trusted.planner`` and the
plant commands only from ``trusted.autopilot``; a second publisher is an ERROR in /diagnostics
naming its node, and its messages do not change what the node does."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from los_mpc_guidance.core import frames
from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.common import RELIABLE_QOS
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

from node_helpers import Spinner, wait_for

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
FILE_ARGS = ['--ros-args', '--params-file', str(CONFIG)]


class Diag(Node):
    def __init__(self, context: object) -> None:
        super().__init__('diag_listener', context=context)
        self.statuses: list[tuple[str, int, str, dict[str, str]]] = []
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)

    def _on(self, m: DiagnosticArray) -> None:
        for s in m.status:
            self.statuses.append((s.name, s.level[0] if isinstance(s.level, bytes) else s.level,
                                  s.message, {kv.key: kv.value for kv in s.values}))

    def of(self, name: str) -> list[tuple[str, int, str, dict[str, str]]]:
        return [s for s in self.statuses if s[0] == name]


def _odom(node: Node) -> Odometry:
    m = Odometry()
    m.header.stamp = node.get_clock().now().to_msg()
    m.header.frame_id, m.child_frame_id = 'odom', 'base_link'
    m.pose.pose.position.y = -4.0
    q = frames.yaw_to_quaternion(0.0)
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    m.twist.twist.linear.x = 0.2
    return m


def test_autopilot_uses_mu_only_from_the_trusted_planner(spinner: Spinner) -> None:
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('trusted.planner', value='mpc_planner')]))
    diag = spinner.add(Diag(spinner.ctx))
    plant = spinner.add(Node('fake_plant', context=spinner.ctx))
    odom = plant.create_publisher(Odometry, 'odom', 10)
    planner = spinner.add(Node('mpc_planner', context=spinner.ctx))
    mu_pub = planner.create_publisher(Float64, 'guidance/mu', RELIABLE_QOS)
    wait_for(lambda: odom.get_subscription_count() > 0 and mu_pub.get_subscription_count() > 0,
             10.0, 'discovery')
    # the trusted planner alone: its mu is used
    end = time.monotonic() + 10.0
    while time.monotonic() < end and ap._ctl.status.mu_commanded == 0.0:
        odom.publish(_odom(plant))
        mu_pub.publish(Float64(data=-0.01))
        time.sleep(0.05)
    assert ap._ctl.status.mu_commanded == pytest.approx(-0.01)
    # a second publisher on guidance/mu: named, and no mu is used any more
    intruder = spinner.add(Node('intruder', context=spinner.ctx))
    bad = intruder.create_publisher(Float64, 'guidance/mu', RELIABLE_QOS)
    wait_for(lambda: bad.get_subscription_count() > 0, 10.0, 'the intruder matched')
    delta = ap.delta
    for _ in range(40):
        odom.publish(_odom(plant))
        bad.publish(Float64(data=5.0))
        mu_pub.publish(Float64(data=-0.01))
        time.sleep(0.05)
    wait_for(lambda: ap.trust.foreign_dropped >= 10, 5.0, 'foreign mu dropped')
    assert ap._ctl.status.mu_commanded != 5.0
    assert abs(ap.delta - delta) <= 0.01 * 3.0, 'a foreign mu moved Delta'
    wait_for(lambda: any(s[1] == 2 and 'intruder' in s[2] for s in diag.of('/autopilot')), 5.0,
             'an ERROR naming the intruder')
    last = [s for s in diag.of('/autopilot') if s[1] == 2][-1]
    assert 'intruder@/guidance/mu' in last[3]['foreign_publishers']
    assert int(last[3]['foreign_dropped']) > 0


def test_plant_uses_commands_only_from_the_trusted_autopilot(spinner: Spinner) -> None:
    plant = spinner.add(VesselPlant(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('trusted.autopilot', value='autopilot')]))
    diag = spinner.add(Diag(spinner.ctx))
    intruder = spinner.add(Node('intruder', context=spinner.ctx))
    surge = intruder.create_publisher(Float64, 'cmd/surge', 10)
    rudder = intruder.create_publisher(Float64, 'cmd/rudder', 10)
    wait_for(lambda: surge.get_subscription_count() > 0 and rudder.get_subscription_count() > 0,
             10.0, 'discovery')
    for _ in range(40):
        surge.publish(Float64(data=1.5))
        rudder.publish(Float64(data=-3.0))
        time.sleep(0.05)
    assert plant.hold.value('surge') == 0.0 and plant.hold.value('rudder') == 0.0
    assert plant.trust.foreign_dropped >= 10
    wait_for(lambda: any(s[1] == 2 and 'intruder' in s[2] for s in diag.of('/vessel_plant')),
             5.0, 'an ERROR naming the intruder')
    spinner.executor.remove_node(intruder)
    intruder.destroy_node()
    spinner.nodes.remove(intruder)
    # the trusted autopilot alone: its commands are used
    ap = spinner.add(Node('autopilot', context=spinner.ctx))
    good = ap.create_publisher(Float64, 'cmd/surge', 10)
    wait_for(lambda: good.get_subscription_count() > 0, 10.0, 'discovery')
    end = time.monotonic() + 10.0
    while time.monotonic() < end and plant.hold.value('surge') != 1.0:
        good.publish(Float64(data=1.0))
        time.sleep(0.05)
    assert plant.hold.value('surge') == 1.0
    assert math.isfinite(plant.state_ned()[0])

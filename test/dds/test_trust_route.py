"""``guidance/route`` trust-checked and bounded (docs/security.md): with ``trusted.route`` set,
another node's route is dropped and named in the autopilot's foreign publishers; a route above
``route.max_waypoints`` (100,000 waypoints, 990 km) is refused naming the bound, the route in
force goes on, and the trusted node's next good route is followed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from dds_helpers import Processes, Spin, stack_argv, wait_for, write_overlay
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as NavPath
from rclpy.node import Node

from los_mpc_guidance import contract as c
from los_mpc_guidance.nodes.common import LATCHED_QOS

pytestmark = pytest.mark.dds


def _path(points: list[tuple[float, float]]) -> NavPath:
    m = NavPath()
    m.header.frame_id = 'odom'
    poses = []
    for x, y in points:
        p = PoseStamped()
        p.header.frame_id = 'odom'
        p.pose.position.x, p.pose.position.y = x, y
        p.pose.orientation.w = 1.0
        poses.append(p)
    m.poses = poses
    return m


class Diagnostics(Node):
    def __init__(self, context: Any) -> None:
        super().__init__('test_diagnostics', context=context)
        self.last: dict[str, dict[str, str]] = {}
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)

    def _on(self, m: DiagnosticArray) -> None:
        for s in m.status:
            self.last[s.name] = {kv.key: kv.value for kv in s.values}


def test_routes_only_from_the_trusted_node_and_within_the_bounds(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    overlay = write_overlay(tmp_path / 'route.yaml', {
        'autopilot': {'trusted': {'route': 'route_writer'}}})
    procs.start('autopilot', stack_argv(overlay, sim_time=False))
    diag = spin.add(Diagnostics(spin.ctx))
    writer = spin.add(Node('route_writer', context=spin.ctx))
    intruder = spin.add(Node('intruder', context=spin.ctx))
    good = writer.create_publisher(NavPath, c.ROUTE, LATCHED_QOS)
    bad = intruder.create_publisher(NavPath, c.ROUTE, LATCHED_QOS)

    def ap() -> dict[str, str]:
        return diag.last.get('/autopilot', {})
    wait_for(lambda: good.get_subscription_count() > 0 and bad.get_subscription_count() > 0
             and 'route_accepted' in ap(), 60.0, 'the autopilot matched and reporting')
    # another node's route: dropped, named
    bad.publish(_path([(0.0, -4.0), (0.0, 40.0)]))
    wait_for(lambda: '/intruder@/guidance/route' in ap().get('foreign_publishers', '')
             and '/intruder@/guidance/route:' in ap().get('foreign_dropped_by', ''), 30.0,
             lambda: f'the intruder named and its route dropped: {ap()}')
    assert ap()['route_accepted'] == '0' and ap()['route_rejected'] == '0', ap()
    # 100,000 waypoints from the trusted node (990 km, legs of 10 m): refused naming the bound
    good.publish(_path([(0.0, 10.0 * i) for i in range(100_000)]))
    wait_for(lambda: ap().get('route_rejected') == '1', 60.0,
             lambda: f'the long route refused: {ap()}\n{procs.log("autopilot")[-2000:]}')
    assert 'route.max_waypoints = 10000' in ap()['last_route_rejection'], ap()
    assert ap()['route_accepted'] == '0'
    assert ('rejected route: guidance/route: 100000 waypoints: a route may have at most '
            'route.max_waypoints = 10000') in procs.log('autopilot')
    # and its next good route is followed
    good.publish(_path([(0.0, -4.0), (0.0, 40.0)]))
    wait_for(lambda: ap().get('route_accepted') == '1', 30.0, lambda: f'the route: {ap()}')
    assert 'new route from guidance/route: 2 waypoints' in procs.log('autopilot')

"""Routes on the nodes (issue 11): ``route.waypoints`` validated at start-up, a ``nav_msgs/Path``
on ``guidance/route`` followed or rejected with a diagnostic, the active route latched on
``guidance/route_active``, ``guidance/state`` carrying the leg and its line, ILOS accepted."""

from __future__ import annotations

import math
import re
import threading
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as NavPath
from node_helpers import Spinner, odometry, wait_for
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray

from los_mpc_guidance import contract as c
from los_mpc_guidance.core.route import load_route
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes import gid_take
from los_mpc_guidance.nodes.common import LATCHED_QOS
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
SURVEY = REPO / 'config' / 'routes' / 'survey.yaml'


def _path(points: list[tuple[float, float]], frame: str = 'odom') -> NavPath:
    m = NavPath()
    m.header.frame_id = frame
    for x, y in points:
        p = PoseStamped()
        p.header.frame_id = frame
        p.pose.position.x, p.pose.position.y = x, y
        p.pose.orientation.w = 1.0
        m.poses.append(p)
    return m


class Peer(Node):
    """Another stack's planner: publishes routes once (latched), feeds odometry, listens."""

    def __init__(self, ctx: Context) -> None:
        super().__init__('route_peer', context=ctx)
        self.route = self.create_publisher(NavPath, c.ROUTE, LATCHED_QOS)
        self.odom = self.create_publisher(type(odometry(self)), c.ODOM, 10)
        self.active: list[list[tuple[float, float]]] = []
        self.states: list[list[float]] = []
        self.diag: list[tuple[int, str, dict[str, str]]] = []
        self.los: list[tuple[float, float]] = []
        self.setpoints: dict[str, list[float]] = {}
        self.create_subscription(NavPath, c.ROUTE_ACTIVE, lambda m: self.active.append(
            [(p.pose.position.x, p.pose.position.y) for p in m.poses]), LATCHED_QOS)
        self.create_subscription(Float64MultiArray, c.GUIDANCE_STATE,
                                 lambda m: self.states.append(list(m.data)), 100)
        self.create_subscription(PointStamped, c.LOS_POINT,
                                 lambda m: self.los.append((m.point.x, m.point.y)), 100)
        for t in (c.HEADING_SETPOINT, c.YAW_RATE_SETPOINT, c.SPEED_SETPOINT):
            self.create_subscription(Float64, t, lambda m, t=t: self.setpoints.setdefault(
                t, []).append(m.data), 100)
        self.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 50)

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            if s.name.endswith('autopilot'):
                level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                self.diag.append((level, s.message, {kv.key: kv.value for kv in s.values}))


def test_a_bad_route_parameter_refuses_start_naming_the_rule(ros_context: Context) -> None:
    with pytest.raises(ParameterError, match=r'route\.waypoints: leg 0 .* must be longer than '
                                             r'route\.switch_distance'):
        AutopilotNode(context=ros_context, parameter_overrides=[
            Parameter('route.waypoints', value=[0.0, 0.0, 2.0, 0.0])])
    with pytest.raises(ParameterError, match=r'route\.waypoints must be a list of floating'):
        AutopilotNode(context=ros_context, parameter_overrides=[
            Parameter('route.waypoints', value=[0, 0, 20, 0])])


def test_ilos_mode_starts_on_the_nodes(ros_context: Context, spinner: Spinner) -> None:
    """Both nodes start in ILOS mode, and the autopilot runs it: 4 m to starboard, its integral
    state y_int (guidance/state) grows from 0 (y_int_dot > 0 for y > 0), where LOS keeps it 0."""
    over = [Parameter('guidance.mode', value='ilos')]
    planner = MpcPlanner(context=ros_context, parameter_overrides=over)
    try:
        assert planner.get_parameter('guidance.mode').value == 'ilos'
        assert planner._cfg.guidance.mode == 'ilos'
    finally:
        planner.destroy_node()
    ap = spinner.add(AutopilotNode(context=ros_context, parameter_overrides=over))
    assert ap.get_parameter('guidance.mode').value == 'ilos'
    peer = spinner.add(Peer(ros_context))
    wait_for(lambda: peer.odom.get_subscription_count() > 0, 10.0, 'the autopilot on odom')
    for _ in range(6):
        peer.odom.publish(odometry(peer))
        wait_for(lambda k=len(peer.states): len(peer.states) > k, 5.0, 'guidance/state')
    y_int = [st[6] for st in peer.states]
    assert peer.states[-1][3] == pytest.approx(4.0)
    assert y_int[0] >= 0.0 and y_int[-1] > 0.0, y_int
    assert all(b >= a for a, b in zip(y_int, y_int[1:])), y_int


def test_route_file_is_followed_and_a_path_replaces_it_a_bad_one_is_rejected(
        ros_context: Context, spinner: Spinner) -> None:
    ap = spinner.add(AutopilotNode(context=ros_context, cli_args=[
        '--ros-args', '--params-file', str(REPO / 'config' / 'guidance.yaml'),
        '--params-file', str(SURVEY), '-p', 'output:=both']))
    peer = spinner.add(Peer(ros_context))
    survey = load_route(SURVEY)
    # the route file's route, latched
    wait_for(lambda: len(peer.active) >= 1, 10.0, 'guidance/route_active')
    assert len(peer.active[-1]) == len(survey.waypoints) >= 7  # the survey: 6 legs at least
    # (Route holds NED (north, east); the Path is odom, ENU (east, north))
    assert peer.active[-1] == [pytest.approx((e, n)) for n, e in survey.waypoints]
    assert peer.active[-1][1][1] == 0.0 and peer.active[-1][1][0] > 0.0  # leg 0: east
    # odometry 4 m to starboard of the first transect: state on leg 0, its line (NED)
    wait_for(lambda: peer.odom.get_subscription_count() > 0, 10.0, 'the autopilot on odom')

    def feed(n: int) -> None:
        for _ in range(n):
            peer.odom.publish(odometry(peer))
            wait_for(lambda k=len(peer.states): len(peer.states) > k, 5.0, 'guidance/state')
    feed(3)
    st = peer.states[-1]
    assert len(st) == len(c.LAYOUTS[c.GUIDANCE_STATE])
    assert st[4] == 0.0 and st[3] == pytest.approx(4.0)
    assert st[7:10] == pytest.approx([0.0, 0.0, math.pi / 2])  # leg 0 along east (NED)
    wait_for(lambda: len(peer.los) >= 1 and c.SPEED_SETPOINT in peer.setpoints, 5.0,
             'los_point and setpoints')
    assert peer.los[-1][1] == pytest.approx(0.0) and peer.los[-1][0] > 3.0  # Delta ahead
    assert peer.setpoints[c.SPEED_SETPOINT][-1] == pytest.approx(0.2)
    # the LOS heading points back towards the path (north of the vessel: ENU yaw > 0)
    assert 0.0 < peer.setpoints[c.HEADING_SETPOINT][-1] < math.pi / 2

    # another stack's planner publishes a route (north along odom +y, then east)
    wait_for(lambda: peer.route.get_subscription_count() > 0, 10.0, 'the autopilot on route')
    peer.route.publish(_path([(0.0, -4.0), (0.0, 20.0), (20.0, 20.0)]))
    wait_for(lambda: ap.route_accepted == 1, 5.0, 'the route accepted')
    wait_for(lambda: len(peer.active) >= 2, 5.0, 'the new route latched')
    assert peer.active[-1] == [(0.0, -4.0), (0.0, 20.0), (20.0, 20.0)]
    feed(2)
    assert peer.states[-1][7:10] == pytest.approx([-4.0, 0.0, 0.0])  # leg 0: north (NED)
    assert peer.states[-1][3] == pytest.approx(0.0)  # the vessel sits on it

    # bad ones: another frame, one waypoint, a NaN, a leg shorter than the switch distance
    bad = [(_path([(0.0, 0.0), (10.0, 0.0)], frame='map'), r"'odom' frame"),
           (_path([(1.0, 1.0)]), r'at least 2 waypoints'),
           (_path([(0.0, 0.0), (math.nan, 1.0)]), r'must be finite'),
           (_path([(0.0, 0.0), (1.0, 0.0), (30.0, 0.0)]), r'longer than route\.switch')]
    for i, (msg, why) in enumerate(bad, start=1):
        peer.route.publish(msg)
        wait_for(lambda i=i: ap.route_rejected == i, 5.0, f'bad route {i} rejected')
        wait_for(lambda why=why: any(
            d[0] == 1 and 'route rejected' in d[1]
            and re.search(why, d[2]['last_route_rejection']) for d in peer.diag), 5.0,
            f'the diagnostic of bad route {i}')
    assert ap.route_accepted == 1 and len(peer.active) == 2  # the good route goes on
    feed(2)
    assert peer.states[-1][7:10] == pytest.approx([-4.0, 0.0, 0.0])
    last = peer.diag[-1][2]
    assert last['route_rejected'] == '4' and last['legs'] == '2'


class _GidSpinner(Spinner):
    """:class:`Spinner` on the executor the node processes spin (writer GIDs, gid_take)."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self.executor = gid_take.GidExecutor(context=ctx)
        self.nodes = []
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = False
        self._thread.start()


@pytest.mark.parametrize('take', ['rclpy', 'gid'])
def test_routes_from_volatile_and_transient_local_writers_and_a_late_joiner(
        ros_context: Context, take: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """guidance/route takes a route from a transient-local writer latched before the autopilot
    started (the late joiner), from a volatile writer (default rclpy QoS, as ``ros2 topic
    pub``) and again from the transient-local one, each once (route_accepted counts 1 per
    publish although a transient-local sample reaches both readers), with rclpy's take and
    with the writer-GID take of the node processes."""
    if take == 'gid':
        if not gid_take.AVAILABLE:
            pytest.skip(f'no writer-GID take here: {gid_take.UNAVAILABLE_REASON}')
        monkeypatch.setattr(gid_take, '_ACTIVE', True)
        spinner: Spinner = _GidSpinner(ros_context)
    else:
        spinner = Spinner(ros_context)
    try:
        peer = spinner.add(Peer(ros_context))
        volatile = peer.create_publisher(NavPath, c.ROUTE, 10)  # rclpy's default: volatile
        latched_route = [(0.0, -4.0), (0.0, 20.0), (20.0, 20.0)]
        peer.route.publish(_path(latched_route))  # before the autopilot exists
        ap = spinner.add(AutopilotNode(context=ros_context))
        assert ap.trust.with_gid is (take == 'gid')
        wait_for(lambda: ap.route_accepted == 1, 10.0, 'the latched route (late joiner)')
        wait_for(lambda: bool(peer.active) and peer.active[-1] == latched_route, 5.0,
                 'the latched route active')
        wait_for(lambda: volatile.get_subscription_count() == 1
                 and peer.route.get_subscription_count() == 2, 10.0,
                 'the volatile writer on one reader, the transient-local one on both')
        volatile.publish(_path([(0.0, 0.0), (30.0, 0.0)]))
        wait_for(lambda: ap.route_accepted == 2, 5.0, 'the volatile writer\'s route')
        wait_for(lambda: peer.active[-1] == [(0.0, 0.0), (30.0, 0.0)], 5.0, 'it is active')
        peer.route.publish(_path([(0.0, 0.0), (0.0, 30.0)]))
        wait_for(lambda: ap.route_accepted == 3, 5.0, 'the transient-local writer\'s route')
        wait_for(lambda: peer.active[-1] == [(0.0, 0.0), (0.0, 30.0)], 5.0, 'it is active')
        # the live transient-local sample reached both readers: its twin was dropped (the
        # latched one came from the writer's history, which only the transient-local reader
        # asks for)
        wait_for(lambda: ap._route_samples.duplicates == 1, 5.0, 'the twin dropped')
        # a later volatile route: once it is active every earlier arrival has been handled
        # (one executor, in order), and it is the fourth route accepted (a twin handled as a
        # route would make it the fifth)
        volatile.publish(_path([(0.0, 0.0), (40.0, 0.0)]))
        wait_for(lambda: peer.active[-1] == [(0.0, 0.0), (40.0, 0.0)], 5.0,
                 'the second volatile route active')
        assert ap.route_accepted == 4 and ap.route_rejected == 0
        assert ap._route_samples.duplicates == 1
    finally:
        spinner.close()

"""The nodes' time and the step odometry's stamp (docs/security.md, "/clock"):

- the future-stamp rule: in lockstep the pinned plant's step odometry is paired by its stamp, so
  a stamp ahead of the node clock is used (the node clock, another of the plant's writers, may
  lag it); free-running the same message is dropped as "in the future". The age bound holds in
  both modes;
- the nodes' own ``/clock`` subscription (``Trust.clock``) in place of rclpy's time source's:
  one ``/clock`` reader per node, reliable keep-all in lockstep, and it drives the node clock.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from los_mpc_guidance.core import frames
from los_mpc_guidance.errors import InputError
from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.common import LOCKSTEP_PUB_QOS, OdomCheck, odometry_state
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner

from node_helpers import Spinner, wait_for

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'


def _odom(stamp_s: float) -> Odometry:
    m = Odometry()
    sec = int(stamp_s)
    m.header.stamp = Time(sec=sec, nanosec=int(round((stamp_s - sec) * 1e9)))
    m.header.frame_id, m.child_frame_id = 'odom', 'base_link'
    m.pose.pose.position.y = -4.0
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = frames.yaw_to_quaternion(0.0)
    m.twist.twist.linear.x = 0.2
    return m


# --- the rule, ROS-free of nodes -------------------------------------------------------------
def test_a_stamp_ahead_of_the_node_clock_is_used_in_lockstep_and_refused_free_running() -> None:
    # the CI case: the odometry of t = 69.00 s at a node clock of 68.48 s (0.52 s behind)
    msg = _odom(69.0)
    state, t = odometry_state(msg, 68.48, OdomCheck(paired_by_stamp=True))
    assert t == 69.0 and state.x == pytest.approx(-4.0)  # NED north = ENU y
    # however far the node clock lags (held at 0 before its first /clock sample)
    assert odometry_state(msg, 0.0, OdomCheck(paired_by_stamp=True))[1] == 69.0
    with pytest.raises(InputError, match=r'stamp 69\.000 s is 0\.520 s in the future '
                                         r'\(limit 0\.5 s\)'):
        odometry_state(msg, 68.48, OdomCheck())


def test_the_age_bound_holds_in_lockstep_too() -> None:
    # a node clock ahead of the step can only be a clock that is not the plant's: refused
    with pytest.raises(InputError, match=r'stamp 69\.000 s is 100\.000 s old'):
        odometry_state(_odom(69.0), 169.0, OdomCheck(paired_by_stamp=True))


# --- in-process nodes --------------------------------------------------------------------------
def _node(cls: type, spinner: Spinner, lockstep: bool, extra: list[Parameter] = ()) -> Any:
    return spinner.add(cls(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)], parameter_overrides=[
        Parameter('use_sim_time', value=True),
        Parameter('lockstep.enabled', value=lockstep), *extra]))


@pytest.mark.ros
@pytest.mark.parametrize('cls', [MpcPlanner, AutopilotNode])
@pytest.mark.parametrize('lockstep', [True, False])
def test_step_odometry_ahead_of_a_lagging_node_clock(spinner: Spinner, cls: type,
                                                     lockstep: bool) -> None:
    """The node clock held at 0 (no /clock yet), odometry of t = 69 s handed to the node's
    odometry callback: used in lockstep, dropped free-running."""
    node = _node(cls, spinner, lockstep)
    assert node.get_clock().now().nanoseconds == 0
    node._on_odom(_odom(69.0))
    if lockstep:
        assert node.odom_dropped == 0
        odom = node.policy.odom if cls is MpcPlanner else node._ctl.odometry
        assert odom is not None and odom[1] == 69.0
    else:
        assert node.odom_dropped == 1


@pytest.mark.ros
@pytest.mark.parametrize('lockstep', [True, False])
def test_the_node_clock_is_fed_by_the_nodes_own_clock_subscription(spinner: Spinner,
                                                                   lockstep: bool) -> None:
    planner = _node(MpcPlanner, spinner, lockstep)
    assert planner._time_source._clock_sub is None, "rclpy's time source still subscribes"
    clock_subs = [s for s in planner.subscriptions if s.topic_name == '/clock']
    assert len(clock_subs) == 1
    qos = clock_subs[0].qos_profile
    if lockstep:
        assert qos.reliability == ReliabilityPolicy.RELIABLE
        assert qos.history == HistoryPolicy.KEEP_ALL
    else:  # (in-process: no GidExecutor, so rclpy's one-per-wake-up take: keep-last 1)
        assert qos.reliability == ReliabilityPolicy.BEST_EFFORT and qos.depth == 1
    src = spinner.add(Node('clock_source', context=spinner.ctx))
    pub = src.create_publisher(Clock, '/clock', LOCKSTEP_PUB_QOS)

    def advanced() -> bool:
        pub.publish(Clock(clock=Time(sec=42)))
        return planner.get_clock().now().nanoseconds == 42 * 10**9
    wait_for(advanced, 10.0, 'the planner clock at the published /clock time')


def _state(t: float) -> Any:
    from los_mpc_guidance import contract as c
    from los_mpc_guidance.nodes.common import stamped_record
    return stamped_record(c.GUIDANCE_STATE, [t, 6.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.ros
def test_a_lockstep_step_whose_odometry_the_planner_drops_is_still_answered(
        spinner: Spinner) -> None:
    """The odometry of the planner instant t = 1 s dropped (a frame the planner does not
    expect): the tick is answered with mu = 0 (counted in ``refused_steps``), so the autopilot,
    waiting for that mu, is not left to be blamed by the plant's watchdog; a step off the
    planner grid is not answered (the plant waits for no mu there), nor a step twice."""
    from los_mpc_guidance import contract as c
    planner = _node(MpcPlanner, spinner, True)
    sent = lambda: dict(planner.out.counters())[f'published./{c.MU_STAMPED}']  # noqa: E731
    bad = _odom(1.0)
    bad.header.frame_id = 'map'
    planner._on_state(_state(1.0))
    planner._on_odom(bad)
    assert planner.odom_dropped == 1 and planner.refused_steps == 1 and sent() == 1
    assert planner.last_status == 'fallback_zero'
    planner._on_odom(bad)  # the same step again: answered once
    assert planner.refused_steps == 1 and sent() == 1
    off = _odom(1.02)
    off.header.frame_id = 'map'
    planner._on_odom(off)  # off the grid first, its state after
    planner._on_state(_state(1.02))
    assert planner.refused_steps == 1 and sent() == 1
    bad2 = _odom(2.0)
    bad2.header.frame_id = 'map'
    planner._on_odom(bad2)  # the odometry first, its state after
    planner._on_state(_state(2.0))
    assert planner.refused_steps == 2 and sent() == 2
    planner._on_odom(_odom(3.0))  # good odometry and its state: a solved tick
    planner._on_state(_state(3.0))
    assert planner.refused_steps == 2 and sent() == 3 and planner.last_status != 'fallback_zero'

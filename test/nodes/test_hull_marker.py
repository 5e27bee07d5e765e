"""The hull marker (los_mpc_guidance/hull_marker.py, no node): a closed outline of the vessel's
length and beam, placed with the vessel's pose in ``odom`` (ENU), stamped with the given time;
and its ``hull.*`` rules."""

from __future__ import annotations

import math

import pytest
from visualization_msgs.msg import Marker

from los_mpc_guidance import contract
from los_mpc_guidance.core import frames
from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.hull_marker import (HullParams, hull_marker, hull_outline,
                                          hull_points_enu)


def _world(msg: Marker) -> list[tuple[float, float]]:
    """The marker's points in its frame, as a viewer draws them (the pose applied)."""
    o, p = msg.pose.orientation, msg.pose.position
    yaw = frames.quaternion_to_yaw(o.x, o.y, o.z, o.w)
    return hull_points_enu(p.x, p.y, yaw, [(q.x, q.y) for q in msg.points])


def test_the_outline_is_closed_and_as_long_and_wide_as_the_hull() -> None:
    pts = hull_outline(2.0, 1.08)
    assert pts[0] == pts[-1] and len(set(pts)) == len(pts) - 1 >= 8
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    assert max(xs) - min(xs) == pytest.approx(2.0) and max(ys) - min(ys) == pytest.approx(1.08)
    assert (max(xs), min(xs)) == pytest.approx((1.0, -1.0))   # centred on base_link
    assert pts[0] == (1.0, 0.0)                                # the stem: forward, on the centreline
    assert [p for p in pts if p[0] == max(xs)] == [pts[0], pts[-1]]   # only the stem is that far
    # port first (FLU: +y), starboard the mirror image
    half = len(pts) // 2
    assert all(y > 0.0 for _, y in pts[1:half]) and all(y < 0.0 for _, y in pts[half:-1])
    assert sorted(pts[1:-1]) == sorted((x, -y) for x, y in pts[1:-1])
    # a simple polygon traversed counter-clockwise: its area is positive and below L B
    area = 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(pts, pts[1:]))
    assert 0.8 * 2.0 * 1.08 < area < 2.0 * 1.08


@pytest.mark.parametrize('psi, bow_dir', [(0.0, (0.0, 1.0)),            # north: ENU +y
                                          (math.pi / 2, (1.0, 0.0)),     # east: ENU +x
                                          (math.pi, (0.0, -1.0)),
                                          (-math.pi / 4, (-math.sqrt(0.5), math.sqrt(0.5)))])
def test_the_heading_turns_the_bow_where_it_points_in_enu(psi: float,
                                                          bow_dir: tuple[float, float]) -> None:
    """psi is the core's heading (NED, clockwise from north): psi = 90 deg is east, which is
    +x of ``odom``; psi = 0 is north, +y."""
    hull = HullParams(length=1.255, beam=0.29)
    north, east = 10.0, -3.0                                   # NED position
    msg = hull_marker([north, east, psi, 0.2, 0.0, 0.0], hull, 0)
    pts = _world(msg)
    assert (msg.pose.position.x, msg.pose.position.y) == (east, north)   # ENU
    # the stem (the outline's first point) half a length ahead along the heading, the middle
    # of the transom half a length behind
    assert pts[0] == pytest.approx((east + 0.6275 * bow_dir[0], north + 0.6275 * bow_dir[1]),
                                   abs=1e-12)
    stern = [w for w, q in zip(pts, msg.points) if q.x == -0.6275]
    assert len(stern) == 2
    mid = ((stern[0][0] + stern[1][0]) / 2, (stern[0][1] + stern[1][1]) / 2)
    assert mid == pytest.approx((east - 0.6275 * bow_dir[0], north - 0.6275 * bow_dir[1]),
                                abs=1e-12)


def test_the_marker_pose_is_the_odometry_pose_of_the_same_state() -> None:
    state = [3.5, -1.25, 0.7, 0.2, 0.01, -0.02]
    f = frames.odometry_fields(state)
    msg = hull_marker(state, HullParams(), 0)
    o = msg.pose.orientation
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (f.x, f.y, 0.0)
    assert (o.x, o.y, o.z, o.w) == (f.qx, f.qy, f.qz, f.qw)


def test_stamp_frame_type_and_size_of_the_message() -> None:
    hull = HullParams(length=2.0, beam=1.08)
    msg = hull_marker([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], hull, 12_300_000_001, 'world')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 300_000_001)
    assert msg.header.frame_id == 'world'
    assert hull_marker([0.0] * 6, hull, 0).header.frame_id == 'odom'
    assert (msg.type, msg.action, msg.ns, msg.id) == (Marker.LINE_STRIP, Marker.ADD, 'hull', 0)
    assert msg.scale.x == pytest.approx(0.108) and msg.color.a == 1.0
    pts = [(p.x, p.y) for p in msg.points]
    assert pts == hull_outline(2.0, 1.08) and all(p.z == 0.0 for p in msg.points)


def test_the_default_size_is_cybership_ii_from_its_vessel_file() -> None:
    assert HullParams().length == load_vessel('cybership2').length == 1.255
    assert HullParams().beam < HullParams().length


def test_the_rate_divides_the_odometry_rate_down() -> None:
    assert HullParams(rate=10.0).every(50.0) == 5
    assert HullParams(rate=12.0).every(50.0) == 4     # about 12 Hz: 12.5 Hz
    assert HullParams(rate=100.0).every(50.0) == 1    # at most every odometry
    assert HullParams(rate=0.0).every(50.0) == 0      # off


@pytest.mark.parametrize('kwargs, match', [
    ({'length': 0.0}, r'hull\.length = 0\.0 must be a finite length > 0 \(m\)'),
    ({'beam': math.nan}, r'hull\.beam = nan must be a finite length > 0'),
    ({'rate': -1.0}, r'hull\.rate = -1\.0 must be finite and >= 0 \(Hz; 0: no hull marker\)'),
])
def test_a_bad_hull_parameter_names_the_rule(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        HullParams(**kwargs)


def test_the_topic_is_in_the_contract_and_recorded_by_default() -> None:
    assert contract.TYPES[contract.HULL] == 'visualization_msgs/msg/Marker'
    assert contract.HULL in contract.RECORDED

"""Known answers for the ENU/FLU <-> NED/FRD conversion (los_mpc_guidance.core.frames)."""

from __future__ import annotations

import math

import pytest

from los_mpc_guidance.core import frames
from los_mpc_guidance.core.guidance import StraightPath
from los_mpc_guidance.errors import InputError, ParameterError


@pytest.mark.parametrize('yaw_enu, psi_ned', [
    (0.0, math.pi / 2),          # heading east
    (math.pi / 2, 0.0),          # heading north
    (math.pi, -math.pi / 2),     # heading west
    (-math.pi / 2, -math.pi),    # heading south (wrapped to [-pi, pi))
    (math.pi / 4, math.pi / 4),  # north-east
])
def test_yaw_to_psi_known_values(yaw_enu: float, psi_ned: float) -> None:
    assert frames.yaw_enu_to_psi_ned(yaw_enu) == pytest.approx(psi_ned, abs=1e-12)
    back = frames.psi_ned_to_yaw_enu(psi_ned)
    assert frames.wrap_angle(back - yaw_enu) == pytest.approx(0.0, abs=1e-12)


def test_positions_and_velocities_swap_and_flip() -> None:
    assert frames.enu_to_ned_position(3.0, -4.0) == (-4.0, 3.0)  # 3 m east, 4 m south
    assert frames.ned_to_enu_position(*frames.enu_to_ned_position(1.5, 2.5)) == (1.5, 2.5)
    assert frames.flu_to_frd_velocity(0.2, 0.1, 0.3) == (0.2, -0.1, -0.3)  # left = -starboard
    assert frames.frd_to_flu_velocity(*frames.flu_to_frd_velocity(0.2, 0.1, 0.3)) == (0.2, 0.1, 0.3)


def test_quaternion_round_trip_and_validity() -> None:
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        q = frames.yaw_to_quaternion(yaw)
        assert frames.quaternion_to_yaw(*q) == pytest.approx(yaw, abs=1e-12)
    with pytest.raises(InputError, match='norm 0'):
        frames.quaternion_to_yaw(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match='norm 2'):
        frames.quaternion_to_yaw(0.0, 0.0, 0.0, 2.0)
    with pytest.raises(InputError, match='not finite'):
        frames.quaternion_to_yaw(0.0, 0.0, math.nan, 1.0)


def test_odometry_heading_north_moving_left() -> None:
    # at (east 1, north 2), yaw 90 deg (facing north), sliding left (west) and turning left (CCW)
    q = frames.yaw_to_quaternion(math.pi / 2)
    s = frames.enu_odometry_to_ned(1.0, 2.0, *q, 0.2, 0.05, 0.1)
    assert (s.x, s.y) == (2.0, 1.0)
    assert s.psi == pytest.approx(0.0, abs=1e-12)
    assert (s.u, s.v, s.r) == (0.2, -0.05, -0.1)  # to port, turning anticlockwise
    with pytest.raises(InputError, match='non-finite'):
        frames.enu_odometry_to_ned(math.inf, 0.0, *q, 0.2, 0.0, 0.0)


def test_path_along_odom_x_is_the_paper_path_rotated() -> None:
    # path along odom +x (east) through the origin; vessel at y_enu = -4 (south = starboard)
    ned = frames.EnuPath(0.0, 0.0, 0.0).to_ned()
    assert ned == StraightPath(0.0, 0.0, math.pi / 2)
    x, y = frames.enu_to_ned_position(10.0, -4.0)
    along, cross = ned.errors(x, y)
    assert along == pytest.approx(10.0)
    assert cross == pytest.approx(4.0)  # the paper's y(0) = +4, positive to starboard
    # heading along the path (yaw 0) is psi_rel = 0
    assert ned.relative_heading(frames.yaw_enu_to_psi_ned(0.0)) == pytest.approx(0.0, abs=1e-12)


def test_path_heading_north_through_a_point() -> None:
    p = frames.EnuPath(5.0, 1.0, math.pi / 2).to_ned()  # northwards through (east 5, north 1)
    assert (p.x0, p.y0, p.course) == pytest.approx((1.0, 5.0, 0.0))
    _, cross = p.errors(*frames.enu_to_ned_position(7.0, 30.0))  # 2 m east = starboard
    assert cross == pytest.approx(2.0)
    with pytest.raises(ParameterError, match='path.course'):
        frames.EnuPath(0.0, 0.0, math.nan)

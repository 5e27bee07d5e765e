"""The ``vessel_plant`` node's messages: the odometry of a state, and its start-up line."""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Odometry

from ..core.frames import OdometryFields
from .common import time_msg


def odometry_msg(f: OdometryFields, t: float, frame_id: str, child_frame_id: str) -> Odometry:
    """``nav_msgs/Odometry`` stamped ``t`` (s): pose ENU in ``frame_id``, twist FLU in
    ``child_frame_id`` (REP-103/105; the fields of :func:`~..core.frames.odometry_fields`)."""
    msg = Odometry()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = f.x, f.y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = f.qx, f.qy, f.qz, f.qw
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = f.u, f.v
    msg.twist.twist.angular.z = f.r
    return msg


def mode_line(settings: Any, lockstep: bool) -> str:
    """The plant's first log line: its step, integrator, rate and time source."""
    s = settings
    return (f'plant: dt={s.dt} s ({s.integrator}), odom {s.odom_rate} Hz, '
            + ('lockstep, publishing /clock' if lockstep else
               f'publishing /clock at x{s.real_time_factor}' if s.publish_clock
               else 'following the node clock'))

"""An independent DDS implementation (Eclipse Cyclone DDS, PyPI ``cyclonedds``) reading the
stack's topics, with hand-written IDL types of the ROS 2 messages (no ROS code at all).

ROS 2 maps topic ``odom`` to the DDS topic ``rt/odom`` and ``nav_msgs/msg/Odometry`` to the
DDS type ``nav_msgs::msg::dds_::Odometry_``. Run as a process by test_cyclone.py with
CYCLONEDDS_URI keeping it on loopback; writes a JSON summary of what it received.

    python cyclone_peer.py --domain 7 --seconds 8 --out result.json
"""


import argparse
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, uint32
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename='builtin_interfaces::msg::dds_::Time_'):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename='std_msgs::msg::dds_::Header_'):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename='geometry_msgs::msg::dds_::Point_'):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename='geometry_msgs::msg::dds_::Quaternion_'):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename='geometry_msgs::msg::dds_::Pose_'):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename='geometry_msgs::msg::dds_::PoseWithCovariance_'):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class Vector3(IdlStruct, typename='geometry_msgs::msg::dds_::Vector3_'):
    x: float64
    y: float64
    z: float64


@dataclass
class Twist(IdlStruct, typename='geometry_msgs::msg::dds_::Twist_'):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename='geometry_msgs::msg::dds_::TwistWithCovariance_'):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Odometry(IdlStruct, typename='nav_msgs::msg::dds_::Odometry_'):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class Float64(IdlStruct, typename='std_msgs::msg::dds_::Float64_'):
    data: float64


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--domain', type=int, required=True)
    ap.add_argument('--seconds', type=float, required=True)
    ap.add_argument('--out', required=True)
    a = ap.parse_args()
    dp = DomainParticipant(a.domain)
    odom_r = DataReader(dp, Topic(dp, 'rt/odom', Odometry))
    mu_r = DataReader(dp, Topic(dp, 'rt/guidance/mu', Float64))
    odom: list = []
    mu: list = []
    end = time.monotonic() + a.seconds
    while time.monotonic() < end and (len(odom) < 200 or len(mu) < 3):
        for s in odom_r.take(N=100):
            p, q, tw = s.pose.pose.position, s.pose.pose.orientation, s.twist.twist
            odom.append({'t': s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec,
                         'frame_id': s.header.frame_id, 'child_frame_id': s.child_frame_id,
                         'x': p.x, 'y': p.y, 'q': [q.x, q.y, q.z, q.w], 'u': tw.linear.x,
                         'v': tw.linear.y, 'r': tw.angular.z})
        mu.extend(float(s.data) for s in mu_r.take(N=100))
        time.sleep(0.01)
    with open(a.out, 'w') as f:
        json.dump({'odom': odom, 'mu': mu}, f)
    return 0


if __name__ == '__main__':
    sys.exit(main())

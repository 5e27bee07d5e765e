"""Regenerate ``test/data/golden_bag/`` (a small rosbag2 Jazzy MCAP bag of a synthetic run).

    .venv/bin/python test/data/make_golden_bag.py        (overwrites test/data/golden_bag/)

Deterministic (fixed times, no randomness); the messages are serialized with the rosbags
typestore, written with ``los_mpc_guidance.bag.writer.BagWriter``. Contents (t = 0..20 s):

- 10 Hz (200 each): ``/odom`` (pose.position.x = index), ``/cmd/surge``, ``/cmd/rudder``,
  ``/guidance/delta`` = 20 + 5 exp(-t/2), ``/guidance/cross_track_error`` y = 10 exp(-t/2)
- 1 Hz (20 each): ``/guidance/mu`` (-0.5, except 1.5 at tick 7: the one violation at a
  sample), ``/guidance/mu_bounds`` = [-1, 1, 0.2, 0.9], ``/guidance/predicted_delta``,
  ``/diagnostics`` (planner: status, solve_time_ms = 5 + k, deadline_misses 1 from tick 12,
  fallbacks 1 from tick 15 (status fallback_zero at 15); autopilot: violations_at_steps 0)
- ``/clock`` at 10 Hz (200), sim time = log time.

Known answers the tests check: counts above; settling time (|y| < 0.05 m to the end) 10.6 s;
constraint violations at samples 1, at steps 0; deadline misses 1; fallbacks 1; solve time
median 14.5 ms, max 24 ms.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from rosbags.typesys import Stores, get_typestore  # noqa: E402

from los_mpc_guidance.bag.writer import BagWriter  # noqa: E402

OUT = HERE / 'golden_bag'
T0_NS = 1_700_000_000 * 10**9
FAST_HZ = 10
DURATION_S = 20
COUNTS = {'/odom': 200, '/cmd/surge': 200, '/cmd/rudder': 200, '/guidance/delta': 200,
          '/guidance/cross_track_error': 200, '/clock': 200, '/guidance/mu': 20,
          '/guidance/mu_bounds': 20, '/guidance/predicted_delta': 20, '/diagnostics': 20}
TYPES = {'/odom': 'nav_msgs/msg/Odometry', '/cmd/surge': 'std_msgs/msg/Float64',
         '/cmd/rudder': 'std_msgs/msg/Float64', '/guidance/delta': 'std_msgs/msg/Float64',
         '/guidance/cross_track_error': 'std_msgs/msg/Float64',
         '/clock': 'rosgraph_msgs/msg/Clock', '/guidance/mu': 'std_msgs/msg/Float64',
         '/guidance/mu_bounds': 'std_msgs/msg/Float64MultiArray',
         '/guidance/predicted_delta': 'std_msgs/msg/Float64MultiArray',
         '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
RELIABLE = {'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
            'durability': 'volatile', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
            'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
            'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
            'avoid_ros_namespace_conventions': False}


def build(out: Path = OUT) -> Path:
    """Write the golden bag into ``out`` (replacing it)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    Time = T['builtin_interfaces/msg/Time']
    Header = T['std_msgs/msg/Header']
    F64 = T['std_msgs/msg/Float64']
    Layout = T['std_msgs/msg/MultiArrayLayout']
    F64A = T['std_msgs/msg/Float64MultiArray']
    KV = T['diagnostic_msgs/msg/KeyValue']
    DS = T['diagnostic_msgs/msg/DiagnosticStatus']
    DA = T['diagnostic_msgs/msg/DiagnosticArray']
    Clock = T['rosgraph_msgs/msg/Clock']
    Odom = T['nav_msgs/msg/Odometry']
    PWC = T['geometry_msgs/msg/PoseWithCovariance']
    TWC = T['geometry_msgs/msg/TwistWithCovariance']
    Pose = T['geometry_msgs/msg/Pose']
    Twist = T['geometry_msgs/msg/Twist']
    Point = T['geometry_msgs/msg/Point']
    Quat = T['geometry_msgs/msg/Quaternion']
    Vec = T['geometry_msgs/msg/Vector3']
    import numpy as np

    def ser(msg: object, typename: str) -> bytes:
        return bytes(ts.serialize_cdr(msg, typename))

    def stamp(ns: int) -> object:
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    if out.exists():
        shutil.rmtree(out)
    w = BagWriter(out, chunk_size=16 * 1024)
    w.open()
    for topic, typename in TYPES.items():
        w.add_topic(topic, typename, [RELIABLE])
    n_fast = FAST_HZ * DURATION_S
    for i in range(n_fast):
        t = i / FAST_HZ
        ns = T0_NS + i * (10**9 // FAST_HZ)
        y = 10.0 * math.exp(-t / 2.0)
        delta = 20.0 + 5.0 * math.exp(-t / 2.0)
        w.write('/clock', ns, ser(Clock(clock=stamp(ns)), TYPES['/clock']))
        odom = Odom(header=Header(stamp=stamp(ns), frame_id='odom'), child_frame_id='base_link',
                    pose=PWC(pose=Pose(position=Point(x=float(i), y=y, z=0.0),
                                       orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
                             covariance=np.zeros(36)),
                    twist=TWC(twist=Twist(linear=Vec(x=2.0, y=0.0, z=0.0),
                                          angular=Vec(x=0.0, y=0.0, z=0.0)),
                              covariance=np.zeros(36)))
        w.write('/odom', ns + 1000, ser(odom, TYPES['/odom']))
        w.write('/cmd/surge', ns + 2000, ser(F64(data=100.0 + y), 'std_msgs/msg/Float64'))
        w.write('/cmd/rudder', ns + 3000, ser(F64(data=-0.1 * y), 'std_msgs/msg/Float64'))
        w.write('/guidance/delta', ns + 4000, ser(F64(data=delta), 'std_msgs/msg/Float64'))
        w.write('/guidance/cross_track_error', ns + 5000,
                ser(F64(data=y), 'std_msgs/msg/Float64'))
        if i % FAST_HZ == 0:
            k = i // FAST_HZ
            mu = 1.5 if k == 7 else -0.5
            w.write('/guidance/mu_bounds', ns + 6000, ser(F64A(
                layout=Layout(dim=[], data_offset=0), data=np.array([-1.0, 1.0, 0.2, 0.9])),
                'std_msgs/msg/Float64MultiArray'))
            w.write('/guidance/mu', ns + 6500, ser(F64(data=mu), 'std_msgs/msg/Float64'))
            w.write('/guidance/predicted_delta', ns + 7000, ser(F64A(
                layout=Layout(dim=[], data_offset=0),
                data=np.array([delta - 0.5 * j for j in range(5)])),
                'std_msgs/msg/Float64MultiArray'))
            planner = DS(level=0, name='mpc_planner: status', message='ok',
                         hardware_id='los_mpc', values=[
                             KV(key='status', value='fallback_zero' if k == 15 else 'optimal'),
                             KV(key='solve_time_ms', value=f'{5.0 + k:.3f}'),
                             KV(key='iterations', value='4'),
                             KV(key='deadline_misses', value='1' if k >= 12 else '0'),
                             KV(key='fallbacks', value='1' if k >= 15 else '0'),
                             KV(key='ticks', value=str(k + 1))])
            autopilot = DS(level=0, name='autopilot: status', message='ok',
                           hardware_id='los_mpc',
                           values=[KV(key='violations_at_steps', value='0')])
            w.write('/diagnostics', ns + 8000, ser(DA(header=Header(stamp=stamp(ns),
                                                                    frame_id=''),
                                                      status=[planner, autopilot]),
                                                   TYPES['/diagnostics']))
    w.close()
    return out


if __name__ == '__main__':
    print(build())

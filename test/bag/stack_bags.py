"""Synthetic bags of a stack run with publish counters (no DDS): the plant's odometry and the
autopilot's commands at 50 Hz, the planner's mu at 1 Hz, each node's /diagnostics at 1 Hz
with ``published.<topic>`` counters, log times in simulated time from t = 0."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from los_mpc_guidance import contract
from los_mpc_guidance.bag.metadata import default_qos
from los_mpc_guidance.bag.writer import BagWriter

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
#: wall-clock offset of the publish times (DDS source timestamps), ns
WALL0 = 1_700_000_000 * 10**9
RATE = 50.0
#: node -> the topics it publishes in these bags (resolved)
NODES = {'/vessel_plant': ('/odom',), '/autopilot': ('/cmd/surge', '/guidance/cross_track_error'),
         '/mpc_planner': ('/guidance/mu',)}


def _time(ns: int) -> object:
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def odom_cdr(stamp_ns: int, x: float) -> bytes:
    """An Odometry with ``header.stamp`` = stamp_ns and position.x = x."""
    o = T['nav_msgs/msg/Odometry'](
        header=T['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id='odom'),
        child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](x=x, y=0.0, z=0.0),
                orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](
                linear=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                angular=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36)))
    return bytes(TS.serialize_cdr(o, 'nav_msgs/msg/Odometry'))


def diag_cdr(stamp_ns: int, node: str, counters: dict[str, int]) -> bytes:
    """A DiagnosticArray with one status named ``node`` carrying ``counters``."""
    kv = [T['diagnostic_msgs/msg/KeyValue'](key=contract.published_key(t), value=str(n))
          for t, n in counters.items()]
    st = T['diagnostic_msgs/msg/DiagnosticStatus'](level=b'\x00'[0], name=node, message='',
                                                    hardware_id='los_mpc', values=kv)
    arr = T['diagnostic_msgs/msg/DiagnosticArray'](
        header=T['std_msgs/msg/Header'](stamp=_time(stamp_ns), frame_id=''), status=[st])
    return bytes(TS.serialize_cdr(arr, 'diagnostic_msgs/msg/DiagnosticArray'))


def f64(v: float) -> bytes:
    """CDR of a std_msgs/Float64."""
    return b'\x00\x01\x00\x00' + struct.pack('<d', v)


def stack_bag(path: Path, duration_s: float = 10.0, record_from_s: float = 0.0,
              drop: tuple[float, float] | None = None, counters: bool = True,
              chunk_size: int = 64 * 1024, recorded_topics: str | None = None,
              hold_ticks: int = 0, hold_recorded_from: int = 0) -> dict[str, int]:
    """Write the bag; returns what the nodes published per topic (before their last status).

    ``record_from_s``: the recorder missed everything published before (a late start);
    ``drop``: (start, end) s of simulated time whose data messages are not in the bag;
    ``hold_ticks``: the plant first publishes this many odometry messages at t = 0 (time
    held), of which the bag holds those from ``hold_recorded_from`` on.
    """
    msgs: list[tuple[int, str, bytes, int]] = []   # (log ns, topic, data, publish ns)
    published = {t: 0 for ts in NODES.values() for t in ts}
    published['/diagnostics'] = 0
    n_ticks = int(round(duration_s * RATE))
    for h in range(hold_ticks):           # the hold: odometry at t = 0, 1 ms of wall apart
        published['/odom'] += 1
        if h >= hold_recorded_from:
            msgs.append((0, '/odom', odom_cdr(0, 0.0), WALL0 - (hold_ticks - h) * 10**6))
    diag_count = {n: 0 for n in NODES}
    for k in range(n_ticks + 1):
        t_ns = int(round(k * 1e9 / RATE))
        t = t_ns * 1e-9
        keep = t >= record_from_s - 1e-9 and not (drop and drop[0] <= t < drop[1])
        pubs: list[tuple[str, bytes]] = []
        if k % int(RATE) == 25:      # every node's diagnostics at x.5 s, before the data
            for node, topics in NODES.items():
                c = {tp: published[tp] for tp in topics}
                c['/diagnostics'] = diag_count[node]
                c['/stack/ready'] = 1          # counted, never recorded
                if not counters:
                    c = {}
                data = diag_cdr(t_ns, node, c)
                diag_count[node] += 1
                published['/diagnostics'] += 1
                if t >= record_from_s - 1e-9:
                    msgs.append((t_ns, '/diagnostics', data, WALL0 + t_ns))
        if k < n_ticks:
            pubs.append(('/odom', odom_cdr(t_ns, float(k))))
            pubs.append(('/cmd/surge', f64(float(k))))
            pubs.append(('/guidance/cross_track_error', f64(4.0 * np.exp(-t / 5.0))))
            if k % int(RATE) == 0:
                pubs.append(('/guidance/mu', f64(0.0)))
        for i, (topic, data) in enumerate(pubs):
            published[topic] += 1
            if keep:
                msgs.append((t_ns, topic, data, WALL0 + t_ns + 1000 * (i + 1)))
    types = {'/odom': 'nav_msgs/msg/Odometry', '/cmd/surge': 'std_msgs/msg/Float64',
             '/guidance/cross_track_error': 'std_msgs/msg/Float64',
             '/guidance/mu': 'std_msgs/msg/Float64',
             '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    custom = {} if recorded_topics is None else {'recorded_topics': recorded_topics}
    with BagWriter(path, chunk_size=chunk_size, custom_data=custom) as w:
        for topic, typename in types.items():
            w.add_topic(topic, typename, [default_qos()])
        for log_ns, topic, data, pub_ns in msgs:
            w.write(topic, log_ns, data, pub_ns)
    # the last diagnostics is at (n_ticks // 50 - 1) + 0.5 s: counted before it
    return published

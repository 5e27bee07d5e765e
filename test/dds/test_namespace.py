"""Another ROS 2 stack can use the nodes: a plain rclpy node in another process, remapped under
a namespace, drives the autopilot (publishes mu) and reads odometry, Delta and the cross-track
error; everything lives under the namespace."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from dds_helpers import Processes, Spin, stack_argv, wait_for, write_overlay
from rclpy.node import Node

pytestmark = pytest.mark.dds

NS = '/vessel1'


def test_plain_rclpy_node_under_a_namespace_drives_the_autopilot(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    overlay = write_overlay(tmp_path / 'overlay.yaml', {
        'autopilot': {'mu_timeout': 1.0}})  # plant follows the wall clock here (no /clock)
    for name in ('vessel_plant', 'autopilot'):
        procs.start(name, stack_argv(overlay, ns=NS, sim_time=False))
    out = tmp_path / 'peer.json'
    peer = procs.start('peer', ['--python', sys.executable, str(Path(__file__).with_name(
        'peer_node.py')), '--seconds', '10', '--mu', '-0.5', '--out', str(out),
        '--ros-args', '-r', f'__ns:={NS}'])
    graph = spin.add(Node('graph_probe', context=spin.ctx))

    def names() -> set[str]:
        return {n for n, _ in graph.get_topic_names_and_types()}
    wait_for(lambda: {f'{NS}/odom', f'{NS}/cmd/surge', f'{NS}/cmd/rudder', f'{NS}/guidance/mu',
                      f'{NS}/guidance/delta'} <= names(), 20.0, 'the namespaced topics')
    assert not {'/odom', '/cmd/surge', '/guidance/mu'} & names()
    wait_for(lambda: peer.poll() is not None, 40.0, 'the peer to finish')
    assert peer.returncode == 0, procs.log('peer')
    r = json.loads(out.read_text())
    assert r['namespace'] == NS
    assert r['odom'] > 30 and r['odom_frames'] == ['odom']  # a default reliable subscriber
    assert r['first_y_enu'] == pytest.approx(-4.0, abs=0.5)  # started 4 m south of the path
    assert r['n_delta'] > 30 and r['n_cross_track'] > 30  # sensor-data subscribers (50 Hz)
    # the peer's mu = -0.5 drove Delta down from 6 (clamped to the admissible interval)
    first, last = r['delta']
    # (wall time: 10 s of the peer's, from its start; beside two busy loops 6 s saw Delta get
    # only to 5.07, the start of the peer's window going to discovery and a starved autopilot)
    assert first == pytest.approx(6.0, abs=0.05) and last < 5.0
    assert last >= 3.2 - 1e-9  # never below Delta1
    assert r['cross_track'][-1] < r['cross_track'][0]  # heading for the path

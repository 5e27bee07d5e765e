"""Routes over DDS (issue 11, part 1): a foreign publisher's ``nav_msgs/Path`` changes the route
of a running stack and a bad one is rejected with a diagnostic while the vessel keeps its route;
``scripts/run_stack.sh --route`` follows a route in lockstep with 0 constraint violations,
draws it in the report's path.png and equals its headless twin."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import threading
from pathlib import Path

import pytest
from dds_helpers import REPO, Observer, Processes, Spin, start_stack, wait_for
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as NavPath
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from los_mpc_guidance import contract as c
from los_mpc_guidance.nodes.common import LATCHED_QOS

pytestmark = pytest.mark.dds

SIM_S = 40.0
RTF = 4.0
NEW_ROUTE = [(0.0, -4.0), (0.0, 40.0)]  # odom: north along x = 0, from the vessel's start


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


class ForeignPlanner(Node):
    """Another stack's planner: publishes a route once (latched), watches the autopilot."""

    def __init__(self, ctx: Context) -> None:
        super().__init__('foreign_planner', context=ctx,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.pub = self.create_publisher(NavPath, c.ROUTE, LATCHED_QOS)
        self._lock = threading.Lock()
        self.states: list[list[float]] = []
        self.active: list[list[tuple[float, float]]] = []
        self.diag: list[tuple[int, str, dict[str, str]]] = []
        self.create_subscription(Float64MultiArray, c.GUIDANCE_STATE, self._on_state, 100)
        self.create_subscription(NavPath, c.ROUTE_ACTIVE, lambda m: self.active.append(
            [(p.pose.position.x, p.pose.position.y) for p in m.poses]), LATCHED_QOS)
        self.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diag, 50)

    def _on_state(self, m: Float64MultiArray) -> None:
        with self._lock:
            self.states.append(list(m.data))

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            if s.name == '/autopilot':
                level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                with self._lock:
                    self.diag.append((level, s.message, {kv.key: kv.value for kv in s.values}))

    def last_state(self) -> list[float]:
        with self._lock:
            return self.states[-1] if self.states else []

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9


def test_a_foreign_path_changes_the_route_and_a_bad_one_is_rejected(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    spin.add(Observer(spin.ctx))
    fp = spin.add(ForeignPlanner(spin.ctx))
    start_stack(procs, tmp_path, rtf=RTF, duration=SIM_S,
                extra={'mpc_planner': {'deadline': 0.9}})
    # the line of config/guidance.yaml, latched (its first 100 m along odom +x)
    wait_for(lambda: bool(fp.active), 30.0, 'guidance/route_active')
    assert [c for p in fp.active[-1] for c in p] == pytest.approx([0.0, 0.0, 100.0, 0.0])
    wait_for(lambda: fp.now() > 5.0 and fp.pub.get_subscription_count() > 0, 30.0, 't = 5 s')
    fp.pub.publish(_path(NEW_ROUTE))
    wait_for(lambda: len(fp.active) >= 2, 10.0, 'the new route on guidance/route_active')
    assert fp.active[-1] == NEW_ROUTE
    # the autopilot follows it: leg 0 of the new route, NED line through (-4, 0) along north
    wait_for(lambda: fp.last_state()[7:10] == [-4.0, 0.0, 0.0], 10.0, 'the new leg in state')
    t_new = fp.now()
    # a bad one: another frame; rejected with a diagnostic, the route goes on
    fp.pub.publish(_path([(0.0, 0.0), (50.0, 0.0)], frame='map'))
    wait_for(lambda: any(d[0] == 1 and 'route rejected' in d[1] for d in fp.diag), 10.0,
             'the diagnostic of the bad route')
    bad = next(d for d in fp.diag if 'route rejected' in d[1])
    assert bad[2]['route_rejected'] == '1' and "'odom' frame" in bad[2]['last_route_rejection']
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, SIM_S / RTF + 60.0, 'the plant to finish')
    assert plant.returncode == 0, procs.log('vessel_plant')
    last = fp.last_state()
    assert last[7:10] == [-4.0, 0.0, 0.0], last  # the vessel kept the good route
    assert fp.active[-1] == NEW_ROUTE and len(fp.active) == 2
    # it turned to it: the cross-track error on the new leg shrank (it started on the line,
    # heading 90 deg off it, and was pulled back)
    assert abs(last[3]) < 1.5, (t_new, last)
    final = fp.diag[-1][2]
    assert final['route_accepted'] == '1' and final['route_rejected'] == '1', final
    assert final['violations_at_steps'] == '0', final


# lockstep: the run's result does not depend on the machine's pace (scripts/test.sh runs it in
# the CPU-bound half)
@pytest.mark.lockstep
@pytest.mark.dds_half  # balances the halves (the dds half mostly waits)
def test_run_stack_follows_a_route_in_lockstep(ros_env: dict[str, str], tmp_path: Path) -> None:
    """run_stack.sh --route: a route file of the survey's form (odom waypoints, switch distance,
    end policy), short enough for the suite: 6 m east, then a 90-degree turn to port (the
    survey's first corner), in 40 simulated s (headless, the switch is at 16.4 s). The whole
    survey over DDS is the README's command (Routes), not a suite test: it is 35 minutes of
    simulated time."""
    route = tmp_path / 'corner.yaml'
    route.write_text('/**:\n  ros__parameters:\n    route:\n'
                     '      waypoints: [0.0, 0.0, 6.0, 0.0, 6.0, 10.0]\n'
                     '      switch_distance: 3.0\n      end_of_route: hold_course\n')
    out = tmp_path / 'run'
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--duration', '40',
                        '--route', str(route), '--out', str(out)], env=ros_env,
                       capture_output=True, text=True, timeout=400)
    text = p.stdout + p.stderr
    assert p.returncode == 0, text[-4000:]
    assert 'constraint violations at samples (mu outside [low, high] of its tick): 0' in text
    assert 'constraint violations at steps (autopilot): 0' in text
    assert 'twin: equal to its headless twin' in text, text[-3000:]
    assert (out / 'report' / 'path.png').stat().st_size > 10_000
    log = (out / 'logs' / 'autopilot.log').read_text()
    assert 'leg 1 active' in log, log[-2000:]
    # the summary's per-leg block, and metrics.json's legs, from the bag's guidance/state
    m = re.search(r'route: 2 legs, 1 switch \(at ([\d.]+) s\)', text)
    assert m and 10.0 < float(m.group(1)) < 30.0, text[-3000:]
    assert re.search(r'^    leg 0: 0\.0-[\d.]+ s, ', text, re.M), text[-3000:]
    legs = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['bag']['legs']
    assert [g['leg'] for g in legs] == [0, 1]
    assert legs[1]['t_start_s'] == pytest.approx(float(m.group(1)), abs=0.05)
    assert all(g['iae_m_s'] > 0.0 for g in legs)


def test_run_stack_runs_the_whole_route_without_duration(ros_env: dict[str, str],
                                                         tmp_path: Path) -> None:
    """--route without --duration: the route's length at u_d + 60 s (20 m: 160 s, the rule of
    los_mpc_paper --route), not the paper's 100 s; Ctrl-C once the nodes run (exit 130)."""
    route = tmp_path / 'corner.yaml'
    route.write_text('/**:\n  ros__parameters:\n    route:\n'
                     '      waypoints: [0.0, 0.0, 10.0, 0.0, 10.0, 10.0]\n')
    out = tmp_path / 'run'
    p = subprocess.Popen([str(REPO / 'scripts' / 'run_stack.sh'), '--route', str(route),
                          '--no-record', '--out', str(out)], env=ros_env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        plant = out / 'logs' / 'vessel_plant.log'
        wait_for(lambda: plant.is_file() or p.poll() is not None, 120.0, 'the plant started')
        overlay = (out / 'run_params.yaml').read_text()
        os.kill(p.pid, signal.SIGINT)
        text, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    assert '--route without --duration: the whole route, 160 s of simulated time' in text, text
    assert '    duration: 160.000000' in overlay, overlay
    assert p.returncode == 130, text


def test_run_stack_refuses_a_bad_route_file_before_starting(ros_env: dict[str, str],
                                                           tmp_path: Path) -> None:
    route = tmp_path / 'one_point.yaml'
    route.write_text('/**:\n  ros__parameters:\n    route:\n      waypoints: [0.0, 0.0]\n')
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--route', str(route), '--out',
                        str(tmp_path / 'run')], env=ros_env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, p.stdout + p.stderr
    assert 'run_stack.sh: --route: ' in p.stderr and 'at least 2 waypoints' in p.stderr, p.stderr
    assert not (tmp_path / 'run').exists()  # nothing started, no output folder


def test_run_stack_refuses_a_missing_route_file(ros_env: dict[str, str], tmp_path: Path) -> None:
    p = subprocess.run([str(REPO / 'scripts' / 'run_stack.sh'), '--route',
                        str(tmp_path / 'nope.yaml')], env=ros_env, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and 'no such (readable) file' in p.stderr, p.stderr

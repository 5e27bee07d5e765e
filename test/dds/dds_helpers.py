"""Helpers of the multi-process DDS tests: start the package's executables in their own process
groups (killed at teardown), write overlay parameter files, observe topics from this process."""

from __future__ import annotations

import math
import subprocess
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray

from lmg_install import LIB
from los_mpc_guidance.core import frames
from los_mpc_guidance.testing.processes import ProcessGroup, wait_for  # noqa: F401 (re-export)

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'guidance.yaml'


class Processes(ProcessGroup):
    """The package's executables (``install/.../lib/los_mpc_guidance/<name>``) in a
    :class:`~los_mpc_guidance.testing.processes.ProcessGroup`; an argv starting with
    ``--python`` runs the rest as given."""

    def start(self, name: str, argv: list[str], exe: str | None = None,  # type: ignore[override]
              env: Mapping[str, str] | None = None) -> subprocess.Popen[bytes]:
        if not LIB.is_dir():
            raise AssertionError('no colcon install: run scripts/setup.sh (scripts/test.sh does)')
        cmd = [str(LIB / (exe or name)), *argv] if not argv or argv[0] != '--python' else argv[1:]
        return super().start(name, cmd, env)


def write_overlay(path: Path, params: Mapping[str, Mapping[str, Any]]) -> Path:
    """A parameter file ``{node: {ros__parameters: {...}}}`` (given after the config, it wins)."""
    path.write_text(yaml.safe_dump({n: {'ros__parameters': dict(p)} for n, p in params.items()}))
    return path


def stack_argv(overlay: Path | None, ns: str | None = None, sim_time: bool = True) -> list[str]:
    argv = ['--ros-args', '--params-file', str(CONFIG)]
    if overlay is not None:
        argv += ['--params-file', str(overlay)]
    if sim_time:
        argv += ['-p', 'use_sim_time:=true']
    if ns:
        argv += ['-r', f'__ns:={ns}']
    return argv


def start_stack(procs: Processes, tmp: Path, rtf: float, duration: float,
                wait_nodes: tuple[str, ...] = ('autopilot', 'mpc_planner', 'test_observer'),
                extra: Mapping[str, Mapping[str, Any]] | None = None, ns: str | None = None,
                nodes: tuple[str, ...] = ('vessel_plant', 'autopilot', 'mpc_planner')) -> None:
    """Start the stack as run_stack.sh does: the plant publishes /clock at ``rtf``, holds time
    until each of ``wait_nodes`` subscribes to odom, and exits after ``duration`` simulated s."""
    params: dict[str, dict[str, Any]] = {'vessel_plant': {
        'publish_clock': True, 'real_time_factor': float(rtf),
        'wait_for_nodes': ','.join(wait_nodes), 'wait_timeout': 60.0, 'duration': float(duration)}}
    for n, p in (extra or {}).items():
        params.setdefault(n, {}).update(p)
    overlay = write_overlay(tmp / 'overlay.yaml', params)
    for n in nodes:
        procs.start(n, stack_argv(overlay, ns))


@dataclass
class Record:
    odom: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, x, y, yaw
    mu: list[tuple[float, float]] = field(default_factory=list)  # receipt sim time, mu
    bounds: list[tuple[float, list[float]]] = field(default_factory=list)
    mu_stamped: list[list[float]] = field(default_factory=list)  # [stamp, mu, low, high]
    delta: list[tuple[float, float]] = field(default_factory=list)
    diag: list[tuple[float, str, int, dict[str, str]]] = field(default_factory=list)


#: the observer's subscriptions to the 50-Hz topics: reliable with a deep reader queue. The DDS
#: threads fill it, this process's executor empties it, so a starved test process (a loaded
#: machine) falls behind without losing samples; best effort with depth 5 lost a quarter of
#: them beside two busy loops at x5.
OBSERVER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class Observer(Node):
    """Records the stack's topics (with use_sim_time: receipt times are simulated)."""

    def __init__(self, context: Context, ns: str = '/', sim_time: bool = True) -> None:
        super().__init__('test_observer', namespace=ns, context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
        self.rec = Record()
        self._lock = threading.Lock()
        self.create_subscription(Odometry, 'odom', self._on_odom, OBSERVER_QOS)
        self.create_subscription(Float64, 'guidance/mu', self._on_mu, 10)
        self.create_subscription(Float64, 'guidance/delta', self._on_delta, OBSERVER_QOS)
        self.create_subscription(Float64MultiArray, 'guidance/mu_bounds', self._on_bounds, 10)
        self.create_subscription(Float64MultiArray, 'guidance/mu_stamped', self._on_mu_stamped,
                                 100)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, m: Odometry) -> None:
        p, q = m.pose.pose.position, m.pose.pose.orientation
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        with self._lock:
            self.rec.odom.append((t, p.x, p.y, frames.quaternion_to_yaw(q.x, q.y, q.z, q.w)))

    def _on_mu(self, m: Float64) -> None:
        with self._lock:
            self.rec.mu.append((self.now(), m.data))

    def _on_delta(self, m: Float64) -> None:
        with self._lock:
            self.rec.delta.append((self.now(), m.data))

    def _on_mu_stamped(self, m: Float64MultiArray) -> None:
        with self._lock:
            self.rec.mu_stamped.append([float(x) for x in m.data])

    def _on_bounds(self, m: Float64MultiArray) -> None:
        with self._lock:
            self.rec.bounds.append((self.now(), list(m.data)))

    def _on_diag(self, m: DiagnosticArray) -> None:
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        with self._lock:
            for s in m.status:
                self.rec.diag.append((t, s.name, s.level[0] if isinstance(s.level, bytes)
                                      else int(s.level), {kv.key: kv.value for kv in s.values}))

    def diagnostics(self, name: str) -> list[dict[str, str]]:
        with self._lock:
            return [d[3] for d in self.rec.diag if d[1] == name]


class Spin:
    """Spins nodes of a private context in a thread; :meth:`close` joins it first."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self.ex = SingleThreadedExecutor(context=ctx)
        self.nodes: list[Node] = []
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def add(self, node: Node) -> Any:
        self.nodes.append(node)
        self.ex.add_node(node)
        return node

    def _run(self) -> None:
        while not self._stop and self.ctx.ok():
            self.ex.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop = True
        self._t.join(5.0)
        for n in reversed(self.nodes):
            self.ex.remove_node(n)
            n.destroy_node()
        self.ex.shutdown(timeout_sec=2.0)


def cross_track(rec: Record) -> tuple[list[float], list[float]]:
    """``(t, y)``: the paper's y from the recorded odometry (path along odom +x, so y = -y_enu)."""
    path = frames.EnuPath(0.0, 0.0, 0.0).to_ned()
    ts, ys = [], []
    for t, x, y, _ in rec.odom:
        xn, yn = frames.enu_to_ned_position(x, y)
        ts.append(t)
        ys.append(path.errors(xn, yn)[1])
    return ts, ys


def finite(xs: list[float]) -> bool:
    return all(math.isfinite(x) for x in xs)

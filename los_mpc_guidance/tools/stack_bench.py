"""``los_mpc_stack_bench``: timing, CPU and memory figures of the running stack over DDS.

Starts ``vessel_plant``, ``autopilot`` and ``mpc_planner`` (and, in ``--soak`` mode, the
``mcap_recorder`` unless ``--no-record``) as separate processes from config/guidance.yaml, in real time
(no /clock), over DDS on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), a domain id of
their own, ``OPENBLAS_NUM_THREADS=1``. An observer node in this process subscribes (reliable) to
``odom``, ``cmd/surge``, ``guidance/cross_track_error`` and ``/diagnostics`` and keeps the DDS
*source timestamps* (the publisher's system clock at publish) of every sample. Then it prints:

- autopilot period jitter: ``|period - 1/rate|`` of successive ``cmd/surge`` source stamps
  (the autopilot publishes cmd/surge first in every tick), p50/p99/max, and missed ticks;
- odometry-to-command latency: every tick's ``cmd/surge`` is paired with the odometry message
  it was computed from - the one whose cross-track error equals the ``cross_track_error`` the
  autopilot published in that tick - and the latency is ``source stamp(cmd/surge) - source
  stamp(odom)``: plant publish -> DDS -> autopilot (waits for its timer) -> publish. Both stamps
  are taken by the same machine clock. Reported for all commands and for the first command per
  odometry message. The autopilot is timer-driven, so this includes the wait for its next tick
  (up to one control period). Plant and autopilot timers keep the phase they got at start-up,
  so the p50 mostly reflects that phase (it differs from run to run); spread and tail are
  transport, scheduling and compute;
- MPC: deadline misses and fallbacks over the run (``/diagnostics`` counters of the planner),
  solve-time distribution (``solve_time_ms``), publish delay after the tick, iterations,
  statuses;
- for scale: the DDS transport delay of odometry (source stamp -> reception stamp in the
  observer process), what the autopilot's subscription sees too;
- CPU per node (``psutil``: process CPU time / wall time, % of one core) and RSS.

``--soak MINUTES`` (default 10 when given without a value) runs the whole stack that long,
samples RSS and CPU per node every ``--sample-s`` s and reports the RSS slope (MB/min, a
least-squares line ``numpy.polyfit`` over the samples after the warm-up, the first
``--warmup-s`` s or 20 % of the run, whichever is shorter) and says whether there is a leak trend
(slope > ``--leak-mb-per-min``, default 0.1 MB/min, i.e. > 6 MB per hour, and RSS at the end above
the warm-up RSS by more than 1 MB).

A benchmark: prints figures, asserts nothing. The process machinery (:class:`Stack`,
:class:`Observer`) is also used by the multi-process fault tests (test/faults).
"""

from __future__ import annotations

import argparse
import bisect
import math
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..testing.processes import NodeProcess, wait_until  # the one process harness
from ..runend import cut_line, plant_cut, plant_span, reached, span_line

PACKAGE = 'los_mpc_guidance'
NODES = ('vessel_plant', 'autopilot', 'mpc_planner')
RECORDER = 'mcap_recorder'


# --- where things are ----------------------------------------------------------------------
def package_prefix() -> Path | None:
    """The install prefix of the package from the ament index (as ``ros2 run`` finds it)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return None
    try:
        return Path(get_package_prefix(PACKAGE))
    except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        return None


def node_command(name: str) -> list[str]:
    """The command line that runs executable ``name``: ``<prefix>/lib/<pkg>/<name>`` from the
    ament index (what ``ros2 run los_mpc_guidance <name>`` runs), else ``python -m`` of the
    node module."""
    prefix = package_prefix()
    if prefix is not None:
        exe = prefix / 'lib' / PACKAGE / name
        if exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    return [sys.executable, '-m', f'{PACKAGE}.nodes.{name}']


def default_config() -> Path:
    """config/guidance.yaml: the installed copy (share/<pkg>/config), else the source tree's."""
    prefix = package_prefix()
    if prefix is not None:
        cfg = prefix / 'share' / PACKAGE / 'config' / 'guidance.yaml'
        if cfg.is_file():
            return cfg
    return Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'


def stack_env(domain_id: int, log_dir: Path, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for the node processes: own domain, loopback discovery, one BLAS thread."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['OPENBLAS_NUM_THREADS'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('ROS_LOG_DIR', str(log_dir / 'ros'))
    env.setdefault('ROS_HOME', str(log_dir / 'ros_home'))
    return env


class Stack:
    """The guidance nodes as separate processes sharing one domain and one parameter file.

    ``params`` maps node name -> ``{parameter: value}`` (dotted names, e.g. ``initial.y``),
    applied through an overlay parameter file after ``config``; floats must be floats.
    """

    def __init__(self, domain_id: int, workdir: Path, config: Path | None = None,
                 env: dict[str, str] | None = None,
                 params: dict[str, dict[str, Any]] | None = None) -> None:
        self.domain_id = domain_id
        self.workdir = Path(workdir)
        self.config = Path(config) if config is not None else default_config()
        self.env = stack_env(domain_id, self.workdir, env)
        self.params: dict[str, dict[str, Any]] = {k: dict(v) for k, v in (params or {}).items()}
        self.procs: dict[str, NodeProcess] = {}

    def overlay(self, name: str, params: dict[str, Any]) -> Path:
        """A parameter file ``{name: {ros__parameters: params}}`` (dotted names nested).

        Given after the main ``--params-file``: with rcl a node-specific value from a parameter
        file wins over ``-p name:=value``, so overrides must be a (later) parameter file.
        """
        import yaml
        tree: dict[str, Any] = {}
        for key, value in params.items():
            *parents, leaf = key.split('.')
            node = tree
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value
        path = self.workdir / 'params' / f'{name}.yaml'
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump({name: {'ros__parameters': tree}}, sort_keys=False))
        return path

    def argv(self, name: str, extra: dict[str, Any] | None = None) -> list[str]:
        """The command line of node ``name``: config file, then an overlay with ``params``."""
        params = dict(self.params.get('/**', {}))  # for every node, then its own
        params.update(self.params.get(name, {}))
        params.update(extra or {})
        argv = node_command(name) + ['--ros-args', '--params-file', str(self.config)]
        if params:
            argv += ['--params-file', str(self.overlay(name, params))]
        return argv

    def start(self, name: str, extra: dict[str, Any] | None = None) -> NodeProcess:
        """Start node ``name`` (again: a fresh process, same log file)."""
        proc = self.procs.get(name)
        argv = self.argv(name, extra)
        if proc is None:
            proc = NodeProcess(name, argv, self.env, self.workdir / 'logs' / f'{name}.log')
            self.procs[name] = proc
        else:
            proc.argv = argv
        proc.start()
        return proc

    def start_all(self, names: Iterable[str] = NODES) -> None:
        for name in names:
            self.start(name)

    def __getitem__(self, name: str) -> NodeProcess:
        return self.procs[name]

    def dead(self) -> list[str]:
        """Names of the started nodes that are no longer running."""
        return [n for n, p in self.procs.items() if not p.alive()]

    def stop_all(self) -> None:
        """Stop every process (reverse start order), bounded."""
        for proc in reversed(list(self.procs.values())):
            proc.stop()

    def logs(self, tail: int = 30) -> str:
        """The last ``tail`` lines of every node's log (for failure messages)."""
        parts = []
        for name, proc in self.procs.items():
            lines = proc.log_text().splitlines()[-tail:]
            parts.append(f'=== {name} (exit {proc.returncode()}) ===\n' + '\n'.join(lines))
        return '\n'.join(parts)


# --- observation ---------------------------------------------------------------------------
@dataclass
class Sample:
    """One received message: DDS source stamp (s, system clock), receipt (monotonic s), value,
    DDS reception stamp in this process (s, system clock)."""

    src: float
    recv: float
    value: Any
    dds_recv: float = math.nan


@dataclass
class DiagSample:
    """One DiagnosticStatus as received: receipt (monotonic s), level, message, key values,
    header stamp of its array (s, the publisher's node clock: simulated under /clock)."""

    recv: float
    level: int
    message: str
    values: dict[str, str]
    stamp: float = math.nan

    def num(self, key: str, default: float = math.nan) -> float:
        try:
            return float(self.values[key])
        except (KeyError, ValueError):
            return default


FLOAT_TOPICS = ('cmd/surge', 'cmd/rudder', 'guidance/mu', 'guidance/delta',
                'guidance/cross_track_error')


@dataclass
class Observer:
    """A subscriber node in a private rclpy Context (its own domain), spun on a thread.

    Records every ``odom`` (value: the cross-track error the autopilot computes from it, the
    core's path errors, and the ENU pose), the Float64 topics of :data:`FLOAT_TOPICS` and every
    ``/diagnostics`` status (keyed by node name without the leading slash). Use as a context
    manager or call :meth:`close`: the executor thread is stopped and joined before the context
    is shut down.
    """

    domain_id: int
    topics: Sequence[str] = FLOAT_TOPICS
    path: Any = None  # core.frames.EnuPath of the stack (default: the config's path)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    data: dict[str, list[Sample]] = field(default_factory=dict)
    diags: dict[str, list[DiagSample]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        from ..core.frames import EnuPath
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self._path_ned = (self.path if self.path is not None else EnuPath()).to_ned()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = rclpy.create_node(f'stack_observer_{os.getpid()}', context=self.context)
        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                         depth=200)
        self.data['odom'] = []
        self.node.create_subscription(Odometry, 'odom', self._on_odom, qos)
        for topic in self.topics:
            self.data[topic] = []
            self.node.create_subscription(
                Float64, topic, lambda m, info, t=topic: self._store(t, info, float(m.data)), qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='stack_observer', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    @staticmethod
    def _stamp(info: Any, key: str) -> float:
        try:
            return float(info[key]) * 1e-9
        except (KeyError, TypeError):
            return time.time()

    def _store(self, topic: str, info: Any, value: Any) -> None:
        s = Sample(self._stamp(info, 'source_timestamp'), time.monotonic(), value,
                   self._stamp(info, 'received_timestamp'))
        with self._lock:
            self.data[topic].append(s)

    def _on_odom(self, msg: Any, info: Any) -> None:
        from ..core.frames import enu_odometry_to_ned
        from ..errors import InputError
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        try:
            st = enu_odometry_to_ned(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y,
                                     tw.angular.z)
            y_e = float(self._path_ned.errors(st.x, st.y)[1])
        except InputError:
            y_e = math.nan
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self._store('odom', info, (y_e, float(p.x), float(p.y), stamp, msg.header.frame_id))

    def _on_diag(self, msg: Any) -> None:
        now = time.monotonic()
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self._lock:
            for st in msg.status:
                level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                self.diags.setdefault(st.name.lstrip('/'), []).append(DiagSample(
                    now, level, st.message, {kv.key: kv.value for kv in st.values}, stamp))

    # --- queries (thread-safe copies) ---------------------------------------------------------
    def samples(self, topic: str, since: float = -math.inf) -> list[Sample]:
        """Samples of ``topic`` received at or after monotonic time ``since``."""
        with self._lock:
            return [s for s in self.data[topic] if s.recv >= since]

    def count(self, topic: str, since: float = -math.inf) -> int:
        return len(self.samples(topic, since))

    def sim_now(self) -> float:
        """Header stamp of the newest odometry (s): the plant's (simulated) time."""
        last = self.last('odom')
        return math.nan if last is None else float(last.value[3])

    def last(self, topic: str) -> Sample | None:
        with self._lock:
            return self.data[topic][-1] if self.data[topic] else None

    def diag(self, node: str, since: float = -math.inf) -> list[DiagSample]:
        """Diagnostics statuses of ``node`` (e.g. ``'autopilot'``) received since ``since``."""
        with self._lock:
            return [d for d in self.diags.get(node, []) if d.recv >= since]

    def last_diag(self, node: str) -> DiagSample | None:
        d = self.diag(node)
        return d[-1] if d else None

    def wait_for(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Poll ``cond`` (bounded by ``timeout`` s)."""
        return wait_until(cond, timeout)

    def publishers(self, topic: str) -> int:
        return self.node.count_publishers(topic)

    def close(self) -> None:
        """Stop and join the spin thread, then destroy the node and shut the context down."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.context.ok():
            self.context.try_shutdown()

    def __enter__(self) -> 'Observer':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- figures -------------------------------------------------------------------------------
def pct(values: Sequence[float] | np.ndarray, q: float) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.percentile(a, q)) if a.size else math.nan


def period_jitter(stamps: Sequence[float], rate: float) -> dict[str, float]:
    """Jitter ``|period - 1/rate|`` (ms) of successive stamps (s); ``missed`` counts periods
    longer than 1.5 nominal periods (each as the whole ticks it lost)."""
    t = np.asarray(stamps, dtype=float)
    if t.size < 3:
        return {'n': float(t.size), 'p50_ms': math.nan, 'p99_ms': math.nan, 'max_ms': math.nan,
                'missed': math.nan, 'rate_hz': math.nan}
    per = np.diff(t)
    nominal = 1.0 / rate
    jit = np.abs(per - nominal) * 1e3
    long = per[per > 1.5 * nominal]
    missed = float(np.sum(np.round(long / nominal) - 1.0))
    return {'n': float(per.size), 'p50_ms': pct(jit, 50), 'p99_ms': pct(jit, 99),
            'max_ms': float(jit.max()), 'missed': missed,
            'rate_hz': float(per.size / (t[-1] - t[0]))}


def pair_commands(odom: Sequence[Sample], cmd: Sequence[Sample], yerr: Sequence[Sample],
                  tol: float = 1e-12, search: int = 25) -> tuple[list[float], list[float], int]:
    """Latencies (ms) ``src(cmd/surge) - src(odom it was computed from)``.

    Each ``guidance/cross_track_error`` sample belongs to the tick whose ``cmd/surge`` is the
    latest published before it; its value identifies the odometry message (the same
    cross-track error, computed by the same core code, within ``tol`` m) among the ``search``
    latest odometry messages published before that command. Returns (all latencies, latencies
    of the first command per odometry message, number of ticks that could not be paired).
    """
    o_src = [s.src for s in odom]
    c_src = [s.src for s in cmd]
    all_ms: list[float] = []
    first: dict[int, float] = {}
    unpaired = 0
    for ys in yerr:
        ci = bisect.bisect_right(c_src, ys.src) - 1
        if ci < 0:
            unpaired += 1
            continue
        tc = c_src[ci]
        oi = bisect.bisect_right(o_src, tc) - 1
        found = -1
        for j in range(oi, max(-1, oi - search), -1):
            if abs(odom[j].value[0] - ys.value) <= tol:
                found = j
                break
        if found < 0:
            unpaired += 1
            continue
        lat = (tc - o_src[found]) * 1e3
        all_ms.append(lat)
        first.setdefault(found, lat)
    return all_ms, list(first.values()), unpaired


@dataclass
class CpuMeter:
    """CPU (% of one core, from process CPU times incl. threads) and RSS of processes."""

    pids: dict[str, int]
    _start: dict[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        import psutil
        self._ps = {n: psutil.Process(p) for n, p in self.pids.items()}
        self.reset()

    def reset(self) -> None:
        now = time.monotonic()
        self._start = {n: (now, self._cpu(p)) for n, p in self._ps.items()}

    @staticmethod
    def _cpu(p: Any) -> float:
        t = p.cpu_times()
        return float(t.user + t.system)

    def cpu_percent(self) -> dict[str, float]:
        import psutil
        now = time.monotonic()
        out = {}
        for n, p in self._ps.items():
            t0, c0 = self._start[n]
            try:
                out[n] = 100.0 * (self._cpu(p) - c0) / max(now - t0, 1e-9)
            except psutil.NoSuchProcess:
                out[n] = math.nan
        return out

    def rss_mb(self) -> dict[str, float]:
        import psutil
        out = {}
        for n, p in self._ps.items():
            try:
                out[n] = p.memory_info().rss / 2**20
            except psutil.NoSuchProcess:
                out[n] = math.nan
        return out


def rss_trend(times_s: Sequence[float], rss: Sequence[float], warmup_s: float,
              leak_mb_per_min: float) -> dict[str, Any]:
    """Least-squares RSS slope (MB/min) over the samples after ``warmup_s``; a leak trend is a
    slope above ``leak_mb_per_min`` together with > 1 MB growth over that window."""
    t = np.asarray(times_s, dtype=float)
    m = np.asarray(rss, dtype=float)
    keep = t >= warmup_s
    t, m = t[keep], m[keep]
    if t.size < 3 or not np.all(np.isfinite(m)):
        return {'slope': math.nan, 'growth': math.nan, 'start': math.nan, 'end': math.nan,
                'leak': False, 'n': int(t.size)}
    slope, _ = np.polyfit(t / 60.0, m, 1)
    growth = float(m[-1] - m[0])
    return {'slope': float(slope), 'growth': growth, 'start': float(m[0]), 'end': float(m[-1]),
            'leak': bool(slope > leak_mb_per_min and growth > 1.0), 'n': int(t.size)}


# --- the benchmark -------------------------------------------------------------------------
def _wait_ready(stack: Stack, obs: Observer, timeout: float) -> None:
    ok = obs.wait_for(lambda: obs.count('cmd/surge') > 5 and obs.count('guidance/mu') > 0
                      and not stack.dead(), timeout)
    if not ok:
        raise RuntimeError('the stack did not come up (no commands or no mu within '
                           f'{timeout:.0f} s)\n' + stack.logs())


def planner_figures(obs: Observer, since: float, before: DiagSample | None) -> dict[str, Any]:
    d = [x for x in obs.diag('mpc_planner', since) if 'solve_time_ms' in x.values]
    last = d[-1] if d else None
    base_miss = before.num('deadline_misses', 0.0) if before else 0.0
    base_fb = before.num('fallbacks', 0.0) if before else 0.0
    solve = [x.num('solve_time_ms') for x in d if x.num('iterations', -1) >= 0]
    statuses: dict[str, int] = {}
    for x in d:
        key = x.values.get('status', '?')
        if key != 'optimal':
            key += f' ({x.message})'
        statuses[key] = statuses.get(key, 0) + 1
    return {
        'ticks': len(d),
        'deadline_misses': (last.num('deadline_misses') - base_miss) if last else math.nan,
        'fallbacks': (last.num('fallbacks') - base_fb) if last else math.nan,
        'solve_ms': solve,
        'delay_ms': [x.num('publish_delay_ms') for x in d],
        'iterations': [x.num('iterations') for x in d if x.num('iterations', -1) >= 0],
        'deadline_ms': last.num('deadline_ms') if last else math.nan,
        'statuses': statuses,
    }


def _dist(name: str, v: Sequence[float], unit: str = 'ms') -> str:
    a = np.asarray([x for x in v if math.isfinite(x)], dtype=float)
    if a.size == 0:
        return f'  {name}: no samples'
    return (f'  {name}: n={a.size} min {a.min():.2f} p50 {pct(a, 50):.2f} p90 {pct(a, 90):.2f} '
            f'p99 {pct(a, 99):.2f} max {a.max():.2f} {unit}')


def run_timing(rate: float, seconds: float, domain_id: int, workdir: Path,
               config: Path | None, warmup: float, trigger: str = 'timer') -> dict[str, Any]:
    """One timing run at autopilot rate ``rate`` (``trigger``: the autopilot's timer or each
    odometry message); prints and returns the figures."""
    stack = Stack(domain_id, workdir / f'rate_{rate:g}_{trigger}', config,
                  params={'autopilot': {'control_rate': float(rate), 'trigger': trigger}})
    obs = Observer(domain_id)
    try:
        stack.start_all()
        _wait_ready(stack, obs, 60.0)
        time.sleep(warmup)  # benchmark warm-up (solver JIT/warm start), not synchronisation
        meter = CpuMeter({n: p.pid for n, p in stack.procs.items()} | {'(observer)': os.getpid()})
        before = obs.last_diag('mpc_planner')
        t0 = time.monotonic()
        time.sleep(seconds)  # the measurement window
        t1 = time.monotonic()
        cpu = meter.cpu_percent()
        rss = meter.rss_mb()
        dead = stack.dead()
    finally:
        obs.close()
        stack.stop_all()
    win = lambda topic: [s for s in obs.data[topic] if t0 <= s.recv <= t1]  # noqa: E731
    cmd, odom, yerr = win('cmd/surge'), win('odom'), win('guidance/cross_track_error')
    jit = period_jitter([s.src for s in cmd], rate)
    lat_all, lat_first, unpaired = pair_commands(odom, cmd, yerr)
    plan = planner_figures(obs, t0, before)
    od = period_jitter([s.src for s in odom], 50.0)
    print(f'\n== autopilot at {rate:g} Hz, {t1 - t0:.1f} s window (after {warmup:.0f} s '
          f'warm-up), domain {domain_id}' + (f'; DIED: {dead}' if dead else ''))
    print(f'  autopilot period jitter |period - {1e3 / rate:.2f} ms| (cmd/surge DDS source stamps): '
          f'n={jit["n"]:.0f} p50 {jit["p50_ms"]:.3f} ms, p99 {jit["p99_ms"]:.3f} ms, '
          f'max {jit["max_ms"]:.3f} ms; achieved {jit["rate_hz"]:.2f} Hz; missed ticks '
          f'{jit["missed"]:.0f}')
    print(f'  plant odom period jitter (50 Hz): p50 {od["p50_ms"]:.3f} ms, p99 '
          f'{od["p99_ms"]:.3f} ms, missed {od["missed"]:.0f}')
    print('  odometry-to-command latency, src stamp(cmd/surge) - src stamp(odom it was computed '
          f'from) [paired via cross_track_error; {unpaired} unpaired]:')
    print(_dist('all commands       ', lat_all))
    print(_dist('first use per odom ', lat_first))
    print('    (the autopilot ticks on its own timer, not on odometry: the p50 is mostly the phase '
          'between the plant\'s and the autopilot\'s timers, set at start-up; spread and tail '
          'are transport, scheduling and compute)')
    print(_dist('odom transport, plant publish -> DDS reception in the observer',
                [(s.dds_recv - s.src) * 1e3 for s in odom]))
    print(f'  MPC: {plan["ticks"]} ticks, deadline misses {plan["deadline_misses"]:.0f}, '
          f'fallbacks {plan["fallbacks"]:.0f}, deadline {plan["deadline_ms"]:.0f} ms, '
          f'statuses {plan["statuses"]}')
    print(_dist('solve time         ', plan['solve_ms']))
    print(_dist('mu publish delay   ', plan['delay_ms']))
    print(_dist('SQP iterations     ', plan['iterations'], unit=''))
    print('  CPU (% of one core) / RSS MB: ' + ', '.join(
        f'{n} {cpu[n]:.1f}% / {rss[n]:.0f} MB' for n in cpu))
    goals = [
        (f'autopilot >= 50 Hz (achieved {jit["rate_hz"]:.1f} Hz)', jit['rate_hz'] >= 49.5),
        (f'p99 period jitter <= 2 ms ({jit["p99_ms"]:.3f} ms)', jit['p99_ms'] <= 2.0),
        (f'odom-to-command latency p99 <= 5 ms ({pct(lat_all, 99):.2f} ms all, '
         f'{pct(lat_first, 99):.2f} ms first use)', pct(lat_all, 99) <= 5.0),
        (f'0 deadline misses at 1 Hz ({plan["deadline_misses"]:.0f})',
         plan['deadline_misses'] == 0),
    ]
    print('  goals: ' + '; '.join(f'{g}: {"MET" if ok else "NOT MET"}' for g, ok in goals))
    return {'rate': rate, 'jitter': jit, 'latency_all': lat_all, 'latency_first': lat_first,
            'planner': plan, 'cpu': cpu, 'rss': rss, 'dead': dead}


def run_soak(minutes: float, domain_id: int, workdir: Path, config: Path | None, rate: float,
             sample_s: float, warmup_s: float, leak_mb_per_min: float,
             record: bool) -> dict[str, Any]:
    """The whole stack for ``minutes``; RSS/CPU per node sampled every ``sample_s`` s."""
    names = list(NODES)
    have_rec = record
    stack = Stack(domain_id, workdir / 'soak', config,
                  params={'autopilot': {'control_rate': float(rate)},
                          RECORDER: {'output_dir': str(workdir / 'soak' / 'bag')}})
    obs = Observer(domain_id)
    total = minutes * 60.0
    times: list[float] = []
    rss: dict[str, list[float]] = {}
    cpu_win: dict[str, list[float]] = {}
    try:
        if have_rec:
            stack.start(RECORDER)
        stack.start_all(names)
        _wait_ready(stack, obs, 60.0)
        meter = CpuMeter({n: p.pid for n, p in stack.procs.items()})
        rss = {n: [] for n in meter.pids}
        cpu_win = {n: [] for n in meter.pids}
        before = obs.last_diag('mpc_planner')
        t0 = time.monotonic()
        window = CpuMeter(dict(meter.pids))
        next_print = 60.0
        while True:
            el = time.monotonic() - t0
            times.append(el)
            for n, v in window.rss_mb().items():
                rss[n].append(v)
            for n, v in window.cpu_percent().items():
                cpu_win[n].append(v)
            window.reset()
            if el >= next_print:
                print(f'  [soak] {el / 60:.1f} min: RSS ' + ', '.join(
                    f'{n} {rss[n][-1]:.1f} MB' for n in rss), flush=True)
                next_print += 60.0
            if el >= total or stack.dead():
                break
            time.sleep(min(sample_s, max(0.0, total - el)))  # sampling period
        cpu = meter.cpu_percent()
        dead = stack.dead()
        t_end = time.monotonic()
    finally:
        obs.close()
        stack.stop_all()
    plan = planner_figures(obs, t0, before)
    cmd = [s for s in obs.data['cmd/surge'] if t0 <= s.recv <= t_end]
    jit = period_jitter([s.src for s in cmd], rate)
    warm = min(warmup_s, 0.2 * total)
    print(f'\n== soak: {times[-1] / 60:.2f} min of the whole stack ({", ".join(stack.procs)}), '
          f'autopilot {rate:g} Hz, RSS/CPU sampled every {sample_s:g} s, domain {domain_id}'
          + (f'; DIED: {dead}' if dead else ''))
    print(f'  RSS trend: least-squares slope over samples after {warm:.0f} s (leak trend = slope '
          f'> {leak_mb_per_min} MB/min and > 1 MB growth)')
    leaks = []
    for n in rss:
        tr = rss_trend(times, rss[n], warm, leak_mb_per_min)
        cw = [c for c in cpu_win[n][1:] if math.isfinite(c)]
        print(f'  {n:<14} RSS {rss[n][0]:.1f} -> {tr["start"]:.1f} (after warm-up) -> '
              f'{tr["end"]:.1f} MB, slope {tr["slope"]:+.4f} MB/min, growth {tr["growth"]:+.2f} '
              f'MB; CPU mean {cpu[n]:.1f}% (per-sample p50 {pct(cw, 50):.1f}%, max '
              f'{max(cw) if cw else math.nan:.1f}%); leak trend: {"YES" if tr["leak"] else "no"}')
        if tr['leak']:
            leaks.append(n)
    print(f'  autopilot over the soak: {jit["rate_hz"]:.2f} Hz, jitter p99 {jit["p99_ms"]:.3f} ms, '
          f'max {jit["max_ms"]:.3f} ms, missed ticks {jit["missed"]:.0f}')
    print(f'  MPC over the soak: {plan["ticks"]} ticks, deadline misses '
          f'{plan["deadline_misses"]:.0f}, fallbacks {plan["fallbacks"]:.0f}, statuses '
          f'{plan["statuses"]}')
    print(_dist('solve time', plan['solve_ms']))
    print(f'  verdict: {"leak trend in " + ", ".join(leaks) if leaks else "no leak trend"}')
    return {'times': times, 'rss': rss, 'cpu': cpu, 'leaks': leaks, 'planner': plan,
            'jitter': jit, 'dead': dead}


def run_lockstep(sim_s: float, domain_id: int, workdir: Path, config: Path | None,
                 record: bool) -> dict[str, Any]:
    """The stack in lockstep (as scripts/run_stack.sh runs it) for ``sim_s`` simulated seconds:
    wall time per 100 simulated s, the step round trip (successive odometry source stamps: plant
    publish -> autopilot -> plant), and CPU seconds per node per 100 simulated s."""
    names = ([RECORDER] if record else []) + list(NODES)
    ready = ','.join(n for n in names if n != 'vessel_plant')
    stack = Stack(domain_id, workdir / 'lockstep', config, params={
        '/**': {'lockstep.enabled': True, 'use_sim_time': True},
        'vessel_plant': {'publish_clock': True, 'use_sim_time': False, 'duration': float(sim_s),
                         'wait_for_ready': ready},
        RECORDER: {'output_dir': str(workdir / 'lockstep' / 'bag')}})
    obs = Observer(domain_id)
    try:
        for n in names:
            stack.start(n)
        meter = CpuMeter({n: p.pid for n, p in stack.procs.items()})
        plant = stack['vessel_plant']
        # the start barrier: until the first odometry, or a node is gone (the plant starts
        # after its wait_timeout at the latest, or refuses a recorded run then)
        obs.wait_for(lambda: obs.count('odom') > 0 or bool(stack.dead()), math.inf)
        t0 = time.monotonic()
        meter.reset()
        cpu: dict[str, float] = {}
        # no wall-clock bound: the run goes on as long as its nodes answer (the plant's
        # watchdog cuts a run no node answers for lockstep.timeout s) and ends when a node exits
        while plant.alive() and not [n for n in stack.dead() if n != 'vessel_plant']:
            # sample while every node runs (the plant's CPU time is gone once it has exited)
            cpu.update({n: v for n, v in meter.cpu_percent().items() if math.isfinite(v)})
            time.sleep(0.25)
        wall = time.monotonic() - t0
        dead = [n for n in stack.dead() if n != 'vessel_plant']
    finally:
        obs.close()
        stack.stop_all()
    code = plant.returncode()
    log = plant.log_text()
    span = plant_span(log)
    cut = ''
    if dead:
        cut = cut_line(span, sim_s, ', '.join(f'{n} exited (exit {stack[n].returncode()})'
                                               for n in dead))
    elif code != 0:
        cut = plant_cut(log) or cut_line(span, sim_s, f'vessel_plant exited with {code}')
    elif not reached(span, sim_s):
        cut = cut_line(span, sim_s, 'vessel_plant ended short of its duration')
    odom = obs.data['odom']
    steps = np.diff([s.src for s in odom]) * 1e3
    per100 = 100.0 / sim_s
    print(f'\n== lockstep: {sim_s:g} simulated s in {wall:.2f} s wall ({sim_s / wall:.1f}x real '
          f'time; {wall * per100:.2f} s per 100 simulated s); plant exit {code}; recorder '
          f'{"on" if record else "off"}; domain {domain_id}')
    print(_dist('step round trip (odometry to next odometry, source stamps)', steps.tolist()))
    print('  where the time goes, CPU s per 100 simulated s: ' + ', '.join(
        f'{n} {cpu[n] / 100.0 * wall * per100:.2f}' for n in cpu)
        + f' (sum {sum(cpu.values()) / 100.0 * wall * per100:.2f} on 2 cores)')
    print(f'  {span_line(span, sim_s)}')
    if cut:
        print(cut)  # the last line: where the run was cut (main exits 1)
    return {'wall_s': wall, 'wall_per_100_s': wall * per100, 'steps_ms': steps, 'cpu': cpu,
            'span_s': span, 'cut': cut}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='los_mpc_stack_bench',
                                     description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--rate', type=float, action='append',
                        help='autopilot control rate, Hz (repeatable; default: 50 and 100)')
    parser.add_argument('--trigger', choices=['timer', 'odom'], default='timer',
                        help="autopilot trigger: its own timer at --rate (default) or each "
                             "odometry message ('odom': commands follow the plant's 50 Hz)")
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='measurement window per rate, s (default 60)')
    parser.add_argument('--warmup', type=float, default=5.0,
                        help='seconds between stack start-up and the window (default 5)')
    parser.add_argument('--soak', type=float, nargs='?', const=10.0, default=None,
                        metavar='MINUTES', help='soak mode: run the whole stack this long '
                        '(default 10 when given)')
    parser.add_argument('--sample-s', type=float, default=5.0,
                        help='soak: RSS/CPU sampling period, s (default 5)')
    parser.add_argument('--warmup-s', type=float, default=60.0,
                        help='soak: samples before this are left out of the RSS trend '
                        '(at most 20 %% of the run; default 60)')
    parser.add_argument('--leak-mb-per-min', type=float, default=0.1,
                        help='soak: RSS slope counted as a leak trend (default 0.1 MB/min)')
    parser.add_argument('--no-record', action='store_true',
                        help='soak, lockstep: no mcap_recorder')
    parser.add_argument('--lockstep', type=float, nargs='?', const=100.0, default=None,
                        metavar='SIM_S', help='lockstep mode (run_stack.sh\'s default): wall time '
                        'per 100 simulated s, step round trip, CPU per node (default 100 s)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for the stack (default: random in 150..229)')
    parser.add_argument('--config', type=Path, default=None,
                        help='parameter file (default: the installed config/guidance.yaml)')
    parser.add_argument('--workdir', type=Path, default=None,
                        help='node logs (and the soak bag) go here (default: a temp dir, kept)')
    args = parser.parse_args(argv)
    rates = args.rate or [50.0, 100.0]
    if any(r <= 0 for r in rates) or args.seconds <= 0 or (args.soak is not None
                                                           and args.soak <= 0):
        parser.error('--rate, --seconds and --soak must be > 0')
    if args.domain_id is not None:
        domain = args.domain_id
    else:  # leased like the tests' domains, so that no test or other bench shares it
        from ..testing.domains import lease_domain
        domain, _lease = lease_domain()  # held until this process exits
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix='lmg-stack-bench-'))
    workdir.mkdir(parents=True, exist_ok=True)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['OPENBLAS_NUM_THREADS'] = '1'
    print(f'los_mpc_stack_bench: {os.cpu_count()} cores, Python {sys.version.split()[0]}, '
          f'config {args.config or default_config()}, nodes {" ".join(node_command(NODES[0]))} '
          f'..., ROS_DOMAIN_ID {domain}, loopback discovery, OPENBLAS_NUM_THREADS=1, real time '
          f'(no /clock); logs in {workdir}', flush=True)
    if args.lockstep is not None:
        res = run_lockstep(args.lockstep, domain, workdir, args.config, not args.no_record)
        return 1 if res['cut'] else 0
    if args.soak is not None:
        run_soak(args.soak, domain, workdir, args.config, rates[0], args.sample_s,
                 args.warmup_s, args.leak_mb_per_min, not args.no_record)
        return 0
    for rate in rates:
        run_timing(rate, args.seconds, domain, workdir, args.config, args.warmup, args.trigger)
        sys.stdout.flush()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

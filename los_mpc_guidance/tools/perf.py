"""``los_mpc_perf``: the lockstep stack's cost against the DDS round-trip floor, in one run.

Prints, measured there and then, one after the other:

1. **the floor**: ``--trips`` rclpy round trips (an ``Odometry`` out, a ``Float64`` back, two
   processes, reliable, ``SingleThreadedExecutor``: :mod:`.floor`): total, per trip, p50, p99;
2. **lockstep** with and without the recorder (the testing harness's
   :func:`~los_mpc_guidance.testing.run_stack`, ``--sim-s`` simulated seconds): the wall time of
   the lockstep phase (the plant's log: from "simulated time starts" to its last step), per 100
   simulated s, its **ratio to the floor** (wall time per step / floor per trip; a step is one
   odometry period, so 100 simulated s at 50 Hz are 5,001 steps as the floor's 5,001 trips), and
   the **CPU per process per step** (``psutil`` CPU times of each node process, sampled every
   0.1 s, over the samples inside the lockstep phase);
3. **the main job**: ``scripts/run_stack.sh --duration SIM_S`` as a subprocess, its phases from
   its output lines (timestamped as they arrive) and its plant's log: start-up (launch to
   "simulated time starts": set-up, domain check, imports, solver builds, the start barrier),
   run (the lockstep phase), stop (stepping ended to the nodes stopped), report
   (``los_mpc_bag report --twin`` up to its ``twin: checking`` line), twin (from there to the
   script's ``output:`` line), total;
4. the load average (``os.getloadavg``) before and after: on a shared machine the figures are
   only comparable with it.

``--quick``: 20 simulated s and 1,001 trips (for a smoke test). A part that does not do what was
asked (a node died, the main job exited non-zero, no answer in the floor) ends the command with
exit 1 and says which; nothing is asserted about the figures.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

from ..errors import GuidanceError
from .floor import Floor, FloorError, measure_floor

NODES = ('mcap_recorder', 'vessel_plant', 'autopilot', 'mpc_planner')
#: the plant's log line: ``[LEVEL] [epoch s] [vessel_plant]: text``
LOG_LINE = re.compile(r'^\[(\w+)\] \[(\d+(?:\.\d+)?)\] \[([^\]]+)\]: (.*)$')
#: the plant waits this long at its end for its readers' acknowledgements when one is missing
#: (the warning "did not acknowledge ... within 2 s"), s
ACK_WAIT_S = 2.0


class PerfError(GuidanceError, RuntimeError):
    """A part of the benchmark did not run as asked; the message names it."""


# --- the plant's log -----------------------------------------------------------------------
@dataclass(frozen=True)
class LockstepSpan:
    """From the plant's log: when simulated time started and stepping ended (epoch s), the
    odometry rate (Hz) and the simulated seconds."""

    start: float
    end: float
    odom_hz: float
    sim_s: float

    @property
    def wall_s(self) -> float:
        return self.end - self.start

    @property
    def steps(self) -> int:
        """Lockstep steps: one per odometry period, t = 0 included."""
        return int(round(self.sim_s * self.odom_hz)) + 1


def plant_span(log_text: str) -> LockstepSpan:
    """The lockstep phase in a plant log. The end is the "simulated ... stopping" line, or, when
    the plant waited :data:`ACK_WAIT_S` for a reader's acknowledgement, that warning's time less
    the wait. Raises :class:`PerfError` naming the missing line."""
    start = end = warn = math.nan
    odom_hz = sim_s = math.nan
    for line in log_text.splitlines():
        m = LOG_LINE.match(line.strip())
        if m is None or m.group(3).rsplit('/', 1)[-1] != 'vessel_plant':
            continue
        t, text = float(m.group(2)), m.group(4)
        if text.startswith('plant:'):
            r = re.search(r'odom ([0-9.]+) Hz', text)
            if r:
                odom_hz = float(r.group(1))
        elif text.endswith('simulated time starts'):
            start = t
        elif 'did not acknowledge' in text and math.isnan(warn):
            warn = t - ACK_WAIT_S
        elif re.match(r'simulated [0-9.]+ s \(duration', text):
            end = t
            sim_s = float(text.split()[1])
    for name, v in (('"plant: ... odom N Hz"', odom_hz), ('"... simulated time starts"', start),
                    ('"simulated N s (duration = ...): stopping"', end)):
        if math.isnan(v):
            raise PerfError(f'the plant log has no line {name}')
    if not math.isnan(warn) and start < warn < end:
        end = warn
    return LockstepSpan(start, end, odom_hz, sim_s)


# --- CPU of the node processes ---------------------------------------------------------------
def _node_name(cmdline: Sequence[str]) -> str | None:
    """Which stack node a child's command line runs (``lib/los_mpc_guidance/<node>`` or
    ``-m los_mpc_guidance.nodes.<node>``), else None."""
    text = ' '.join(cmdline[:3])
    for n in NODES:
        if f'los_mpc_guidance/{n}' in text or f'los_mpc_guidance.nodes.{n}' in text:
            return n
    return None


@dataclass
class CpuSampler:
    """Samples, every ``period`` s on a thread, the CPU time (user + system, s) of every stack
    node among this process's descendants: ``samples[node] = [(epoch s, cpu s), ...]``."""

    period: float = 0.1
    samples: dict[str, list[tuple[float, float]]] = field(default_factory=dict)

    def __enter__(self) -> 'CpuSampler':
        import psutil
        self._me = psutil.Process()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='cpu_sampler', daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        import psutil
        names: dict[int, str] = {}
        while not self._stop.is_set():
            for p in self._me.children(recursive=True):
                try:
                    name = names.get(p.pid)
                    if name is None:  # (not cached while unknown: a child just forked still
                        # has this process's command line until it execs)
                        name = _node_name(p.cmdline())
                        if name is None:
                            continue
                        names[p.pid] = name
                    t = p.cpu_times()
                    self.samples.setdefault(name, []).append((time.time(), t.user + t.system))
                except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                    continue
            self._stop.wait(self.period)

    def per_step_ms(self, span: LockstepSpan) -> dict[str, float]:
        """CPU ms per lockstep step of each node: its CPU rate over its samples inside the span
        times the span's wall time per step."""
        out = {}
        for n in NODES:
            inside = [s for s in self.samples.get(n, []) if span.start <= s[0] <= span.end]
            if len(inside) < 2 or inside[-1][0] - inside[0][0] <= 0.0:
                continue
            rate = (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])
            out[n] = 1e3 * rate * span.wall_s / span.steps
        return out


# --- the parts ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Lockstep:
    record: bool
    span: LockstepSpan
    cpu_ms: dict[str, float]

    @property
    def per_100_s(self) -> float:
        return self.span.wall_s * 100.0 / self.span.sim_s

    @property
    def ms_per_step(self) -> float:
        return 1e3 * self.span.wall_s / self.span.steps

    def ratio(self, floor: Floor) -> float:
        """Wall time per lockstep step / floor time per round trip."""
        return self.ms_per_step / floor.per_trip_ms


def run_lockstep(sim_s: float, record: bool, workdir: Path, domain_id: int | None) -> Lockstep:
    """``sim_s`` simulated s of the lockstep stack through the testing harness."""
    from ..testing import StackError, private_domain, run_stack
    with private_domain(domain_id) as dom, CpuSampler() as cpu:
        try:
            result = run_stack(sim_s, workdir=workdir, domain=dom, record=record)
        except StackError as err:
            raise PerfError(f'lockstep run (recorder {"on" if record else "off"}) failed: '
                            f'{err}') from err
    span = plant_span(result.log('vessel_plant'))
    cpu_ms = cpu.per_step_ms(span)
    expected = [n for n in NODES if record or n != 'mcap_recorder']
    missing = [n for n in expected if n not in cpu_ms]
    if missing:
        raise PerfError(f'no CPU samples of {", ".join(missing)} inside the lockstep phase '
                        f'(recorder {"on" if record else "off"})')
    return Lockstep(record, span, cpu_ms)


@dataclass(frozen=True)
class MainJob:
    """The phases of ``scripts/run_stack.sh`` (s)."""

    startup: float
    run: float
    stop: float
    report: float
    twin: float
    total: float
    exit_code: int


def run_stack_script() -> Path:
    """scripts/run_stack.sh of the source tree this package was imported from."""
    return Path(__file__).resolve().parents[2] / 'scripts' / 'run_stack.sh'


def _lines(proc: subprocess.Popen[str]) -> Iterator[tuple[float, str]]:
    assert proc.stdout is not None
    for line in proc.stdout:
        yield time.time(), line.rstrip('\n')


def run_main_job(sim_s: float, workdir: Path, domain_id: int | None,
                 script: Path | None = None, timeout_s: float | None = None) -> MainJob:
    """Run ``run_stack.sh --duration sim_s`` and time its phases."""
    from ..testing import private_domain
    script = script or run_stack_script()
    if not script.is_file():
        raise PerfError(f'{script}: no such file (the main job needs the source tree\'s '
                        'scripts/run_stack.sh; give --run-stack or --skip-main-job)')
    out = workdir / 'main_job'
    limit = timeout_s if timeout_s is not None else 30.0 * sim_s + 300.0
    marks: dict[str, float] = {}
    text: list[str] = []
    with private_domain(domain_id) as dom:
        t0 = time.time()
        proc = subprocess.Popen(['bash', str(script), '--duration', f'{sim_s:g}', '--out',
                                 str(out)], env=dom.env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                                start_new_session=True)
        timer = threading.Timer(limit, proc.terminate)  # SIGTERM: run_stack.sh stops its nodes
        timer.start()
        try:
            for t, line in _lines(proc):
                text.append(line)
                # the report ends where its twin check starts (``report --twin``, one process)
                for key, prefix in (('stopped', '[run_stack] logs:'),
                                    ('reported', 'twin: checking against'),
                                    ('reported', '[run_stack] report:'),
                                    ('output', '[run_stack] output:')):
                    if line.startswith(prefix) and key not in marks:
                        marks[key] = t
            code = proc.wait()
        finally:
            timer.cancel()
        t_exit = time.time()
    tail = '\n'.join(text[-30:])
    if code != 0:
        raise PerfError(f'{script.name} exited with {code}:\n{tail}')
    missing = [k for k in ('stopped', 'reported', 'output') if k not in marks]
    if missing:
        raise PerfError(f'{script.name} printed no {", ".join(missing)} line:\n{tail}')
    span = plant_span((out / 'logs' / 'vessel_plant.log').read_text(errors='replace'))
    return MainJob(startup=span.start - t0, run=span.wall_s, stop=marks['stopped'] - span.end,
                   report=marks['reported'] - marks['stopped'],
                   twin=marks['output'] - marks['reported'], total=t_exit - t0, exit_code=code)


# --- the command -------------------------------------------------------------------------
def _load() -> str:
    a, b, c = os.getloadavg()
    return f'{a:.2f} {b:.2f} {c:.2f} (1, 5, 15 min) on {os.cpu_count()} cores'


def lockstep_lines(ls: Lockstep, floor: Floor) -> list[str]:
    tag = 'on' if ls.record else 'off'
    cpu = ', '.join(f'{n} {ls.cpu_ms[n]:.3f}' for n in NODES if n in ls.cpu_ms)
    return [f'lockstep, recorder {tag}: {ls.per_100_s:.3f} s per 100 simulated s '
            f'({ls.span.wall_s:.3f} s for {ls.span.sim_s:g} simulated s, {ls.span.steps} steps, '
            f'{ls.ms_per_step:.3f} ms per step)',
            f'lockstep, recorder {tag}: ratio to the floor {ls.ratio(floor):.3f} '
            f'(= {ls.ms_per_step:.3f} ms per step / {floor.per_trip_ms:.3f} ms per trip)',
            f'lockstep, recorder {tag}: CPU ms per step: {cpu}']


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='los_mpc_perf',
                                     description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--sim-s', type=float, default=None,
                        help='simulated seconds per lockstep run and main job (default 100)')
    parser.add_argument('--trips', type=int, default=None,
                        help='round trips of the floor (default 5001)')
    parser.add_argument('--quick', action='store_true',
                        help='20 simulated s and 1,001 trips (unless given)')
    parser.add_argument('--skip-main-job', action='store_true',
                        help='do not run scripts/run_stack.sh')
    parser.add_argument('--run-stack', type=Path, default=None,
                        help='the main job\'s script (default: the source tree\'s '
                             'scripts/run_stack.sh)')
    parser.add_argument('--profile', action='store_true',
                        help='instead: a per-step cost profile, every node under cProfile, '
                             'recorder on (--sim-s, default 20)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for every part (default: a leased one per part)')
    parser.add_argument('--workdir', type=Path, default=None,
                        help='logs, bags and the main job\'s output (default: a temp dir, kept)')
    args = parser.parse_args(argv)
    sim_s = args.sim_s if args.sim_s is not None else (
        20.0 if args.quick or args.profile else 100.0)
    trips = args.trips if args.trips is not None else (1001 if args.quick else 5001)
    if not (math.isfinite(sim_s) and sim_s > 0.0):
        parser.error(f'--sim-s {sim_s}: must be a finite number > 0')
    if trips < 1:
        parser.error(f'--trips {trips}: must be at least 1')
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix='lmg-perf-'))
    workdir.mkdir(parents=True, exist_ok=True)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if args.profile:
        from .stack_profile import run_profile
        print(f'load average before: {_load()}', flush=True)
        try:
            lines = run_profile(sim_s, workdir, args.domain_id)
        except PerfError as err:
            print(f'los_mpc_perf: {err}', file=sys.stderr)
            return 1
        for line in lines:
            print(line)
        print(f'load average after: {_load()}', flush=True)
        return 0
    print(f'los_mpc_perf: {sim_s:g} simulated s, {trips} round trips; Python '
          f'{sys.version.split()[0]}; work in {workdir}', flush=True)
    print(f'load average before: {_load()}', flush=True)
    try:
        from ..testing import private_domain
        with private_domain(args.domain_id) as dom:
            floor = measure_floor(trips, dom.env, workdir / 'floor')
        print(f'floor: {floor.line()}', flush=True)
        runs = []
        for record in (True, False):
            ls = run_lockstep(sim_s, record, workdir / ('lockstep_rec' if record else
                                                        'lockstep_norec'), args.domain_id)
            runs.append(ls)
            for line in lockstep_lines(ls, floor):
                print(line, flush=True)
        if not args.skip_main_job:
            job = run_main_job(sim_s, workdir, args.domain_id, args.run_stack)
            print(f'main job (run_stack.sh --duration {sim_s:g}): start-up {job.startup:.3f} s, '
                  f'run {job.run:.3f} s, stop {job.stop:.3f} s, report {job.report:.3f} s, twin '
                  f'{job.twin:.3f} s, total {job.total:.3f} s (exit {job.exit_code})', flush=True)
    except (PerfError, FloorError) as err:
        print(f'los_mpc_perf: {err}', file=sys.stderr)
        print(f'load average after: {_load()}', flush=True)
        return 1
    print(f'load average after: {_load()}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

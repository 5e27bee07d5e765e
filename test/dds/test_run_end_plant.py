"""How a lockstep run ends when the plant itself fails (docs/running.md): a plant stopped
mid-run (SIGSTOP) is seen by the autopilot's watch on it (no step and no status for
``lockstep.timeout`` s): ``scripts/run_stack.sh`` prints a last line naming vessel_plant and the
simulated span, exits 1, every node ends and the bag stays readable; a recorded run whose
recorder is not ready, the start barrier making no progress for ``wait_timeout`` s, is refused
(exit 2, the refusal naming the recorder) and publishes no step.

The waits are events (odometry counted by an observer, a process's exit); the wall-clock
bounds are only against a hung test.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from dds_helpers import LIB, REPO, Observer, Processes, Spin, stack_argv, wait_for, write_overlay
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.node import Node

from los_mpc_guidance import contract as c

pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

SCRIPT = str(REPO / 'scripts' / 'run_stack.sh')
#: lockstep.timeout of these runs (wall s): short, so that the test is quick; the plant's own
#: statuses come every 1.25-1.5 s, well inside it
TIMEOUT_S = 3.0
#: a bound against a hung test only (set-up, a few simulated s, the report on a loaded machine)
RUN_BOUND_S = 300.0
#: odometry steps the observer counts before the plant is stopped (2 simulated s at 50 Hz)
STEPS_BEFORE_STOP = 100
CUT_RE = r'\[run_stack\] run cut at t = (?P<t>[0-9.]+) of (?P<d>[0-9.]+) s: (?P<why>.*)'


class OdomCounter(Node):
    def __init__(self, context: object) -> None:
        super().__init__('test_odom_counter', context=context)
        self.stamps: list[float] = []
        self._lock = threading.Lock()
        self.create_subscription(Odometry, 'odom', self._on, 1000)

    def _on(self, m: Odometry) -> None:
        with self._lock:
            self.stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    def count(self) -> int:
        with self._lock:
            return len(self.stamps)


class FakePlantStatus(Node):
    """Another node publishing, at 5 Hz of wall time, a status named like the plant's: not
    the plant's writer, so it must not keep the autopilot's watch on the plant waiting."""

    def __init__(self, context: object) -> None:
        super().__init__('test_fake_plant_status', context=context)
        self.sent = 0
        self._pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(0.2, self._tick)

    def _tick(self) -> None:
        self._pub.publish(DiagnosticArray(status=[DiagnosticStatus(
            name='/vessel_plant', hardware_id='cybership2', message='lockstep: waiting')]))
        self.sent += 1


def _env(ros_env: dict[str, str]) -> dict[str, str]:
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    return env


def _pids(transcript: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r'started (\w+) \(pid (\d+)\)', transcript)}


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_stopped_plant_cuts_the_run_naming_it_and_the_span(
        ros_env: dict[str, str], spin: Spin, tmp_path: Path) -> None:
    """SIGSTOP on the plant after 100 odometry steps (and never a SIGCONT from the test): the
    autopilot hears neither a step nor a status for lockstep.timeout = 3 s and cuts the run;
    run_stack.sh's last line names vessel_plant and the span (at least the steps seen), exit
    1; every node's process group is gone (the stopped plant is continued with its SIGINT, or
    killed); the bag is readable and holds the steps up to the span. A status named like the
    plant's from another node, all along, changes nothing: only the plant's writer counts."""
    from los_mpc_guidance.testing import read_run
    counter = spin.add(OdomCounter(spin.ctx))
    fake = spin.add(FakePlantStatus(spin.ctx))
    out, transcript = tmp_path / 'run', tmp_path / 'transcript.txt'
    with open(transcript, 'w') as f:
        p = subprocess.Popen([SCRIPT, '--duration', '100', '--lockstep-timeout', str(TIMEOUT_S),
                              '--out', str(out)], env=_env(ros_env), stdout=f,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        wait_for(lambda: counter.count() >= STEPS_BEFORE_STOP or p.poll() is not None,
                 RUN_BOUND_S, lambda: f'{STEPS_BEFORE_STOP} steps: {counter.count()}')
        assert p.poll() is None, transcript.read_text()
        plant = _pids(transcript.read_text())['vessel_plant']
        os.killpg(plant, signal.SIGSTOP)
        seen = max(counter.stamps)
        p.wait(RUN_BOUND_S)
    finally:
        if p.poll() is None:  # a hung run (its nodes: ros_env's reap at the teardown)
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    text = transcript.read_text()
    lines = text.strip().splitlines()
    assert p.returncode == 1, text
    assert fake.sent >= 5 * TIMEOUT_S, fake.sent  # the fake statuses went on past the timeout
    m = re.fullmatch(CUT_RE, lines[-1])
    assert m, text
    assert m['d'] == '100.0' and seen <= float(m['t']) < 100.0, (seen, lines[-1])
    assert m['why'] == ('vessel_plant published no step for 3.0 s (lockstep.timeout; no status '
                        'either: stopped or hung)'), m['why']
    assert f'[run_stack] simulated {m["t"]} of 100.0 s' in lines
    assert 'twin:' not in text
    pids = _pids(text)
    assert set(pids) == {'mcap_recorder', 'vessel_plant', 'autopilot', 'mpc_planner'}, pids
    for name, pgid in pids.items():
        assert _group_gone(pgid), f'{name} (group {pgid}) is still running'
    run = read_run(out / 'bag')
    assert len(run.cross_track) >= STEPS_BEFORE_STOP - 1
    assert run.cross_track.t[-1] <= float(m['t']) + 1e-6


def _overlay(tmp: Path) -> Path:
    return write_overlay(tmp / 'overlay.yaml', {
        '/**': {'lockstep': {'enabled': True, 'timeout': TIMEOUT_S},
                'trusted': {'planner': 'mpc_planner', 'autopilot': 'autopilot',
                            'plant': 'vessel_plant'}},
        'vessel_plant': {'publish_clock': True, 'duration': 10.0, 'wait_timeout': 3.0,
                         'wait_for_ready': 'mcap_recorder,autopilot,mpc_planner'}})


def test_a_recorded_run_without_its_recorder_is_refused_and_publishes_no_step(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    """The plant waits for mcap_recorder (a recorded run), which never starts: once the barrier
    has made no progress for wait_timeout = 3 s the plant refuses the run (exit 2, `run
    refused: mcap_recorder not ready ...`) and publishes no odometry - its statuses reach the
    observer, their odom counter stays 0."""
    obs = spin.add(Observer(spin.ctx, sim_time=False))
    overlay = _overlay(tmp_path)
    for n in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(n, stack_argv(overlay))
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, RUN_BOUND_S, 'the plant to refuse the run')
    log = procs.log('vessel_plant')
    assert plant.returncode == 2, log
    assert re.search(r'run refused: mcap_recorder not ready, and the start barrier made no '
                     r'progress for wait_timeout = 3\.0 s \(a recorded run does not start '
                     r"without its recorder; not ready: \[[^]]*'mcap_recorder'", log), log
    assert 'simulated time starts' not in log and 'Traceback' not in log
    statuses = [v for _, name, _, v in obs.rec.diag if name == '/vessel_plant']
    assert statuses, 'no status of the plant reached the observer'
    assert all(v.get(c.published_key('/odom')) == '0' for v in statuses), statuses[-1]
    assert obs.rec.odom == []


RECORDER_STUB = """#!{python}
# a recorder that never gets ready (no ROS node at all); ends on SIGINT
import signal, time
signal.signal(signal.SIGINT, lambda *_: exit(0))
while True:
    time.sleep(0.1)
"""
PLANT_WRAPPER = """#!/usr/bin/env bash
# the real plant with a short start barrier (wait_timeout is not in any parameter file, so -p
# sets it)
exec "{lib}/vessel_plant" "$@" -p wait_timeout:=3.0
"""
ROS2_STANDIN = """#!/usr/bin/env bash
prefix={prefix}
case "$1 $2" in
  "pkg prefix") echo "$prefix" ;;
  "pkg executables") for f in "$prefix"/lib/los_mpc_guidance/*; do
                       echo "los_mpc_guidance $(basename "$f")"; done ;;
  "run los_mpc_guidance") shift 2; exe=$1; shift
                          exec "$prefix/lib/los_mpc_guidance/$exe" "$@" ;;
  *) exit 1 ;;
esac
"""


def test_run_stack_refuses_a_recorded_run_whose_recorder_is_not_ready(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    """Through scripts/run_stack.sh (recording asked, the recorder a stand-in that never gets
    ready): exit 2, the refusal naming mcap_recorder last, no run cut, no report, no twin."""
    prefix = tmp_path / 'prefix'
    lib = prefix / 'lib' / 'los_mpc_guidance'
    lib.mkdir(parents=True)
    (lib / 'mcap_recorder').write_text(RECORDER_STUB.format(python=sys.executable))
    (lib / 'vessel_plant').write_text(PLANT_WRAPPER.format(lib=LIB))
    for n in ('autopilot', 'mpc_planner'):
        (lib / n).symlink_to(LIB / n)
    for n in ('mcap_recorder', 'vessel_plant'):
        (lib / n).chmod(0o755)
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    (bin_dir / 'ros2').write_text(ROS2_STANDIN.format(prefix=prefix))
    (bin_dir / 'ros2').chmod(0o755)
    env = dict(_env(ros_env), PATH=f'{bin_dir}:{ros_env["PATH"]}')
    p = subprocess.Popen([SCRIPT, '--duration', '10', '--out', str(tmp_path / 'run')], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        text, _ = p.communicate(timeout=RUN_BOUND_S)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    lines = text.strip().splitlines()
    assert p.returncode == 2, text
    assert re.fullmatch(r'\[run_stack\] run refused: mcap_recorder not ready, and the start '
                        r'barrier made no progress for wait_timeout = 3\.0 s \(.*\) '
                        r'\(refused to start: exit 2\)', lines[-1]), text
    assert 'run cut' not in text and 'twin:' not in text and 'bag:' not in text
    assert '[run_stack] simulated 0.0 of 10.0 s' in lines
    plant_log = (tmp_path / 'run' / 'logs' / 'vessel_plant.log').read_text()
    assert 'simulated time starts' not in plant_log

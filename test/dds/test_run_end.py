"""How ``scripts/run_stack.sh`` ends a run (docs/running.md): no wall-clock bound; the plant's
lockstep watchdog names the node that answered no step; every early end prints one
``run cut at t = T of D s: why`` line last with an exit code of its own; the summary gives the
simulated span against the requested one; ``--on-timeout free_run`` through the script; one
stack per domain without a race; a full disk under the bag; the stop order of the children.

The only wall-clock waits here are the faults themselves (a node stopped for twice
``lockstep.timeout``) and generous bounds against a hung test (``RUN_BOUND_S``): what is
asserted is simulated time, exit codes and lines, never the pace.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from dds_helpers import LIB, REPO, wait_for
from shared_runs import MainJob

pytestmark = pytest.mark.dds

SCRIPT = str(REPO / 'scripts' / 'run_stack.sh')
#: lockstep.timeout of config/guidance.yaml (wall s)
TIMEOUT_S = 10.0
#: a bound against a hung test only (set-up, a run of a few simulated s, the report and the
#: twin on a loaded 2-core machine take well under a minute)
RUN_BOUND_S = 240.0
CUT_RE = r'\[run_stack\] run cut at t = (?P<t>[0-9.]+) of (?P<d>[0-9.]+) s: (?P<why>.*)'


def _env(ros_env: dict[str, str]) -> dict[str, str]:
    env = dict(ros_env)
    env.pop('ROS_LOG_DIR', None)
    return env


def _start(env: dict[str, str], *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([SCRIPT, *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _finish(p: subprocess.Popen[str], bound: float = RUN_BOUND_S) -> str:
    try:
        text, _ = p.communicate(timeout=bound)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    return text


def _barrier_passed(out: Path) -> bool:
    log = out / 'logs' / 'vessel_plant.log'
    return log.is_file() and 'simulated time starts' in log.read_text(errors='replace')


def _node_pid(text_so_far: Path, node: str) -> int:
    m = re.search(rf'started {node} \(pid (\d+)\)', text_so_far.read_text())
    assert m, text_so_far.read_text()
    return int(m.group(1))


@pytest.mark.lockstep
@pytest.mark.dds_half  # 20 s of a stopped autopilot: waiting, in the dds half
def test_a_stopped_autopilot_cuts_the_run_naming_it_and_the_span(ros_env: dict[str, str],
                                                                  tmp_path: Path) -> None:
    """SIGSTOP on the autopilot for twice lockstep.timeout: the plant's watchdog cuts the run;
    the last line names the autopilot and the simulated span, the summary says `simulated T of
    30.0 s`, the exit code is 1 (not 0, not the twin's 4)."""
    out, transcript = tmp_path / 'run', tmp_path / 'transcript.txt'
    with open(transcript, 'w') as f:
        p = subprocess.Popen([SCRIPT, '--duration', '30', '--out', str(out)], env=_env(ros_env),
                             stdout=f, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    try:
        wait_for(lambda: _barrier_passed(out), RUN_BOUND_S, 'the stack to run')
        pgid = _node_pid(transcript, 'autopilot')
        os.killpg(pgid, signal.SIGSTOP)
        stopped_at = time.monotonic()
        # the plant cuts the run lockstep.timeout after the last answered step; the autopilot
        # stays stopped for twice that (then run_stack.sh's own stop sends SIGCONT with SIGINT)
        while p.poll() is None and time.monotonic() - stopped_at < 2 * TIMEOUT_S:
            time.sleep(0.2)
        p.wait(RUN_BOUND_S)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    text = transcript.read_text()
    lines = text.strip().splitlines()
    assert p.returncode == 1, text
    m = re.fullmatch(CUT_RE, lines[-1])
    assert m, text
    assert m['d'] == '30.0' and float(m['t']) < 30.0
    assert m['why'].startswith('autopilot answered no step for 10.0 s (lockstep.timeout; '
                               'no cmd/stamped for t = '), m['why']
    assert f'[run_stack] simulated {m["t"]} of 30.0 s' in lines
    assert 'twin:' not in text  # a cut run has no twin to equal


@pytest.mark.lockstep
@pytest.mark.dds_half  # 20 s of a stopped autopilot: waiting, in the dds half
def test_on_timeout_free_run_through_the_script(ros_env: dict[str, str], tmp_path: Path) -> None:
    """--on-timeout free_run: the autopilot stopped for longer than lockstep.timeout, then
    resumed; the plant leaves lockstep and runs on to --duration. The run reaches its span but
    not in lockstep: exit 6, the `lockstep left at t = ...` line last, no twin check."""
    out, transcript = tmp_path / 'run', tmp_path / 'transcript.txt'
    with open(transcript, 'w') as f:
        p = subprocess.Popen([SCRIPT, '--duration', '14', '--on-timeout', 'free_run', '--out',
                              str(out)], env=_env(ros_env), stdout=f, stderr=subprocess.STDOUT,
                             text=True, start_new_session=True)
    try:
        wait_for(lambda: _barrier_passed(out), RUN_BOUND_S, 'the stack to run')
        pgid = _node_pid(transcript, 'autopilot')
        os.killpg(pgid, signal.SIGSTOP)
        plant_log = out / 'logs' / 'vessel_plant.log'
        try:
            wait_for(lambda: 'lockstep left at t = ' in plant_log.read_text(), RUN_BOUND_S,
                     'the plant to leave lockstep')
        finally:
            os.killpg(pgid, signal.SIGCONT)
        p.wait(RUN_BOUND_S)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    text = transcript.read_text()
    lines = text.strip().splitlines()
    assert p.returncode == 6, text
    assert re.fullmatch(r'\[run_stack\] lockstep left at t = [0-9.]+ of 14\.0 s: autopilot '
                        r'answered no step for 10\.0 s .*; running on freely \(zero commands '
                        r'after cmd_timeout = 0\.5 s\) \(--on-timeout free_run: no twin check\)',
                        lines[-1]), text
    assert '[run_stack] simulated 14.0 of 14.0 s' in lines
    assert 'run cut' not in text and 'twin:' not in text


def test_two_starts_0_2_s_apart_one_runs_the_other_exits_2(ros_env: dict[str, str],
                                                         tmp_path: Path) -> None:
    """Two run_stack.sh on one domain started 0.2 s apart: the check and the start hold the
    domain's lock until the nodes are in the graph, so the second one finds the first one's
    nodes: one runs to its end (exit 0), the other refuses (exit 2, the message naming the
    domain and the nodes) and starts nothing."""
    env = _env(ros_env)
    a = _start(env, '--duration', '4', '--no-record', '--out', str(tmp_path / 'a'))
    time.sleep(0.2)
    b = _start(env, '--duration', '4', '--no-record', '--out', str(tmp_path / 'b'))
    ta, tb = _finish(a), _finish(b)
    codes = sorted([a.returncode, b.returncode])
    assert codes == [0, 2], f'a: exit {a.returncode}\n{ta}\nb: exit {b.returncode}\n{tb}'
    ran, refused = (ta, tb) if a.returncode == 0 else (tb, ta)
    assert (f'ROS_DOMAIN_ID={ros_env["ROS_DOMAIN_ID"]} already has nodes of a stack: '
            in refused and '/vessel_plant' in refused and 'One stack per domain' in refused), \
        refused
    assert 'started' not in refused
    assert '[run_stack] simulated 4.0 of 4.0 s' in ran.splitlines()


def _mount_tmpfs(where: Path, size: str) -> bool:
    """A tiny tmpfs (root only); False when it cannot be mounted."""
    where.mkdir()
    if os.geteuid() != 0:
        return False
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(where)],
                       capture_output=True, text=True)
    return r.returncode == 0


def _umount(where: Path) -> None:
    subprocess.run(['umount', '-l', str(where)], capture_output=True)


@pytest.mark.lockstep
@pytest.mark.dds_half  # balances the halves (the dds half mostly waits)
def test_a_full_disk_under_the_bag_ends_the_run_with_its_code(ros_env: dict[str, str],
                                                              tmp_path: Path) -> None:
    """The bag on a 512-KB tmpfs and a run of 1000 simulated s (about 20 MB of bag): the recorder
    cannot write, ends the run; run_stack.sh exits 5 and its last line says `disk full at
    t = ...`; the report says what it can without a traceback. (Without root - no mount - the
    bag's folder is unwritable instead: the recorder cannot create the bag, the same code.)"""
    small = tmp_path / 'small'
    mounted = _mount_tmpfs(small, '512k')
    try:
        if not mounted:
            small.chmod(0o555)
        out = tmp_path / 'run'
        p = _start(_env(ros_env), '--duration', '1000', '--out', str(out), '--bag',
                   str(small / 'bag'))
        text = _finish(p, 600.0)
    finally:
        if mounted:
            _umount(small)
    lines = text.strip().splitlines()
    assert p.returncode == 5, text
    m = re.fullmatch(CUT_RE, lines[-1])
    assert m and m['d'] == '1000.0' and float(m['t']) < 1000.0, text
    if mounted:
        assert re.match(r'disk full at t = [0-9.]+ s: cannot write .*No space left on device',
                        m['why']), m['why']
    else:
        assert m['why'].startswith('bag unwritable at t = 0.0 s: cannot create the bag'), m['why']
    assert 'Traceback' not in text
    assert 'Traceback' not in (out / 'logs' / 'mcap_recorder.log').read_text()


ROS2_STANDIN = """#!/usr/bin/env bash
# stand-in for ros2cli: `ros2 pkg prefix|executables` and `ros2 run` as ros2cli does them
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


def _ros2_on_path(tmp_path: Path, env: dict[str, str], prefix: Path) -> dict[str, str]:
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir(exist_ok=True)
    shim = bin_dir / 'ros2'
    shim.write_text(ROS2_STANDIN.format(prefix=prefix))
    shim.chmod(0o755)
    return dict(env, PATH=f'{bin_dir}:{env["PATH"]}')


@pytest.mark.lockstep
def test_an_incomplete_bag_is_printed_last_with_exit_3(ros_env: dict[str, str],
                                                       tmp_path: Path) -> None:
    """The audit's `bag INCOMPLETE: ...` line (from los_mpc_bag report, exit 3) is the script's
    last line and its exit code is 3 (the twin is not compared). The report is the real one on
    the real bag; a wrapper adds the audit's verdict (the audit itself: test/bag/test_audit.py)."""
    env = _ros2_on_path(tmp_path, _env(ros_env), LIB.parents[1])
    fake = tmp_path / 'bin' / 'los_mpc_bag'
    # (report BAG --out DIR, without --twin: an incomplete bag ends the report before its twin)
    fake.write_text(f"""#!/usr/bin/env bash
if [ "$1" = report ]; then
  "{LIB / 'los_mpc_bag'}" "${{@:1:4}}" || exit $?
  echo "bag INCOMPLETE: /cmd/surge 3 of 500 missing (gaps: t = 1.00-1.04 s)"; exit 3
fi
"{LIB / 'los_mpc_bag'}" "$@"
""")
    fake.chmod(0o755)
    p = _start(env, '--duration', '3', '--out', str(tmp_path / 'run'))
    text = _finish(p)
    lines = text.strip().splitlines()
    assert p.returncode == 3, text
    assert lines[-1] == ('[run_stack] bag INCOMPLETE: /cmd/surge 3 of 500 missing (gaps: '
                         't = 1.00-1.04 s)'), text
    assert '[run_stack] simulated 3.0 of 3.0 s' in lines and 'twin:' not in text


STUB_NODE = """#!{python}
# a node that ignores SIGINT and SIGTERM and logs when each arrives (monotonic s); Python, as
# bash cannot trap a signal ignored on entry (SIGINT, in a background job of a script)
import os, signal, sys, time
name = os.path.basename(sys.argv[0])
def note(sig, _frame):
    with open({events!r}, 'a') as f:
        f.write(f'{{name}} {{signal.Signals(sig).name[3:]}} {{time.monotonic()}}\\n')
signal.signal(signal.SIGINT, note)
signal.signal(signal.SIGTERM, note)
if name == 'vessel_plant':
    print('simulated time starts', flush=True)
while True:
    time.sleep(0.05)
"""


def test_stop_order_sigint_then_sigterm_after_5_s_then_sigkill_recorder_last(
        ros_env: dict[str, str], tmp_path: Path) -> None:
    """Ctrl-C to run_stack.sh stops the children one after the other in reverse start order,
    the recorder last; each gets SIGINT, SIGTERM 5 s later, SIGKILL 3 s after that (stand-in
    nodes that ignore both signals and log when they arrive)."""
    prefix = tmp_path / 'prefix'
    lib = prefix / 'lib' / 'los_mpc_guidance'
    lib.mkdir(parents=True)
    events = tmp_path / 'events.txt'
    for n in ('mcap_recorder', 'vessel_plant', 'autopilot', 'mpc_planner'):
        (lib / n).write_text(STUB_NODE.format(python=sys.executable, events=str(events)))
        (lib / n).chmod(0o755)
    env = _ros2_on_path(tmp_path, _env(ros_env), prefix)
    env['LMG_DOMAIN_CHECK_WAIT'] = '0.1'
    out = tmp_path / 'run'
    p = _start(env, '--duration', '10', '--out', str(out))
    try:
        wait_for(lambda: _barrier_passed(out) and (out / 'logs' / 'mpc_planner.log').is_file(),
                 RUN_BOUND_S, 'the stand-in stack to start')
        time.sleep(0.5)
        os.kill(p.pid, signal.SIGINT)
        text = _finish(p)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, text
    ev = [(line.split()[0], line.split()[1], float(line.split()[2]))
          for line in events.read_text().splitlines()]
    order = ['mpc_planner', 'autopilot', 'vessel_plant', 'mcap_recorder']
    assert [(n, s) for n, s, _ in ev] == [(n, s) for n in order for s in ('INT', 'TERM')], ev
    for i, n in enumerate(order):
        t_int, t_term = ev[2 * i][2], ev[2 * i + 1][2]
        # SIGTERM after the 5-s wait (a busy machine only makes it later), the next node after
        # the 3-s wait for SIGKILL
        assert t_term - t_int >= 4.9, (n, ev)
        if i + 1 < len(order):
            assert ev[2 * i + 2][2] - t_term >= 2.9, (n, ev)
    assert 'did not stop on SIGINT: SIGTERM' in text and 'did not stop on SIGTERM: SIGKILL' in text
    assert re.search(r'run cut at t = \? of 10\.0 s: interrupted', text.strip().splitlines()[-1]), text


@pytest.mark.lockstep
@pytest.mark.timeout(1200)  # the default 100 simulated s in lockstep; a loaded machine's pace
def test_the_main_job_runs_the_paper_end_to_end(main_job: MainJob) -> None:
    """`scripts/run_stack.sh` with no option (the README's main job: 100 simulated s, lockstep,
    recorded, into runs/<UTC time>): exit 0, the bag complete, the run bit-identical to its
    headless twin, the summary `simulated 100.0 of 100.0 s` last. No wall-clock bound: the
    test's own bound is only against a hung run. (The run: test/conftest.py's ``main_job``,
    shared with test/bag/test_bag_reproduces_mu.py.)"""
    text = main_job.text
    lines = text.strip().splitlines()
    assert main_job.returncode == 0, text
    assert 'bag complete' in text
    assert re.search(r'^twin: equal to its headless twin \(bit-identical\): 5001 odometry, '
                     r'max \|y - y_twin\| = 0 m; 100 ticks', text, re.M), text
    assert lines[-1] == '[run_stack] simulated 100.0 of 100.0 s', text
    assert 'run cut' not in text
    out = main_job.out
    assert out.parent == main_job.runs_dir and (out / 'bag' / 'metadata.yaml').is_file()

"""Signals at any moment (issue 10): Ctrl-C (SIGINT) to scripts/run_stack.sh during set-up
(0.5 s, 1.5 s: setup.sh and the domain check), while the nodes start, and during the run stops
it within a bound with exit 130, leaves no process behind (psutil: no process carries this
run's marker in its environment), no Traceback in any log, and a readable bag if recording
had started."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import uuid
from pathlib import Path
from typing import Any

import psutil
import pytest
from dds_helpers import REPO, wait_for

from los_mpc_guidance.bag.reader import open_bag

pytestmark = pytest.mark.dds

#: from the signal to the script's exit: the nodes' stop (5 s each at most before SIGTERM), the
#: recorder's close and the bag report on a loaded 2-core machine
STOP_BOUND_S = 60.0


def _marked(marker: str) -> list[psutil.Process]:
    out = []
    for p in psutil.process_iter():
        try:
            if p.environ().get('LMG_SIGNAL_TEST') == marker:
                out.append(p)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
    return out


@pytest.mark.parametrize('when', ['0.5s', '1.5s', 'starting', 'running'])
def test_sigint_at_any_moment_stops_run_stack(ros_env: dict[str, str], tmp_path: Path,
                                              when: str) -> None:
    out_dir = tmp_path / 'run'
    marker = uuid.uuid4().hex
    env = dict(ros_env, LMG_SIGNAL_TEST=marker)
    env.pop('ROS_LOG_DIR', None)
    if when == 'starting':
        env['LMG_DOMAIN_CHECK_WAIT'] = '0.1'
    args = ['--duration', '1000']  # lockstep, recording (the defaults)
    # at 0.5 s the script starts as from a background job of a non-interactive shell (a CI
    # runner, `run_stack.sh &` in a script): SIGINT ignored on entry, which bash cannot trap;
    # the script re-execs itself with SIGINT's default disposition, so the signal still stops it
    ignored = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if when == '0.5s' else None
    p = subprocess.Popen([str(REPO / 'scripts' / 'run_stack.sh'), *args, '--out', str(out_dir)],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True, preexec_fn=ignored)
    logs = out_dir / 'logs'
    try:
        if when in ('0.5s', '1.5s'):
            time.sleep(float(when[:-1]))
        elif when == 'starting':  # the recorder and the plant started, the others starting
            wait_for(lambda: (logs / 'vessel_plant.log').is_file(), 60.0, 'the plant started')
            time.sleep(0.2)
        else:
            plant = logs / 'vessel_plant.log'
            wait_for(lambda: plant.is_file() and 'simulated time starts' in plant.read_text(),
                     90.0, 'the stack to run')
            time.sleep(1.0)
        t0 = time.monotonic()
        os.kill(p.pid, signal.SIGINT)
        text, _ = p.communicate(timeout=STOP_BOUND_S)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    print(f'{when}: exit {p.returncode} {took:.1f} s after SIGINT')
    assert p.returncode == 130, text
    assert took < STOP_BOUND_S
    left = _marked(marker)
    assert not left, [(q.pid, q.name()) for q in left]
    assert 'Traceback' not in text, text
    if logs.is_dir():
        for log in logs.rglob('*.log'):
            assert 'Traceback' not in log.read_text(errors='replace'), (log, log.read_text())
    if when == 'running':
        bag = open_bag(out_dir / 'bag')  # readable: summary and metadata written
        assert '/odom' in bag.topics


def test_planner_stops_cleanly_on_the_first_sigint_mid_solve(procs: Any, tmp_path: Path) -> None:
    """A solve under way (2 wall s before every SQP iteration: every solve outlasts its tick):
    one SIGINT stops the planner - the solve cut, the worker joined - exit 0, no Traceback."""
    from dds_helpers import start_stack
    start_stack(procs, tmp_path, rtf=1.0, duration=1000.0, wait_nodes=('autopilot', 'mpc_planner'),
                extra={'mpc_planner': {'test.solve_delay_s': 2.0}})
    log = lambda: procs.log('mpc_planner')  # noqa: E731
    wait_for(lambda: 'is still running' in log(), 90.0, 'a tick while the solve runs')
    planner = procs.procs['mpc_planner']
    t0 = time.monotonic()
    planner.send_signal(signal.SIGINT)
    rc = planner.wait(timeout=30.0)
    took = time.monotonic() - t0
    print(f'planner: exit {rc} {took:.1f} s after SIGINT mid-solve')
    assert rc == 0, log()
    assert took < 2.0 + 2.0 * 2.0 + 5.0  # the bounded join (2 s + 2 solve delays) and margin
    assert 'Traceback' not in log(), log()

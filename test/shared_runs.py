"""Helpers of the tests that share one run among several tests (module- or session-scoped
fixtures): the child processes' environment on a leased ROS domain.

A shared run checks several properties of one run, each in a test of its own; the run is made
once, at the first test that asks for it, and its processes stopped when the scope ends.
"""

from __future__ import annotations

import contextlib
import os
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from los_mpc_guidance.testing.domains import leased_domain


def child_env(tmp: Path, domain: int) -> dict[str, str]:
    """Environment for child processes on ``domain`` (leased by the caller): own ROS_HOME/log
    dir under ``tmp``, loopback discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    # the caller holds the domain's lease for its children: a run_stack.sh among them takes
    # <id>.start.lock instead of the lease itself (see scripts/run_stack.sh)
    env['LMG_DOMAIN_LEASED'] = str(domain)
    env['ROS_HOME'] = str(tmp / 'ros_home')
    env['ROS_LOG_DIR'] = str(tmp / 'ros_log')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                          'LOCALHOST')
    env['OPENBLAS_NUM_THREADS'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def reap(tmp: Path) -> list[int]:
    """Kill (SIGCONT, SIGKILL) every process still running with :func:`child_env`'s
    ``ROS_HOME`` of ``tmp``: whatever a test started on its leased domain (a node in a process
    group of its own that a killed ``run_stack.sh`` left behind, a stopped plant) must not
    outlive the lease, or the next test on that domain meets its nodes. Returns their pids."""
    mark = f'ROS_HOME={tmp / "ros_home"}'.encode() + b'\0'
    found = []
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            env = (proc / 'environ').read_bytes()
        except OSError:  # gone, or not ours
            continue
        if b'\0' + mark in b'\0' + env:
            pid = int(proc.name)
            for sig in (signal.SIGCONT, signal.SIGKILL):
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, sig)
            found.append(pid)
    return found


@contextlib.contextmanager
def shared_domain(tmp: Path) -> Iterator[tuple[int, dict[str, str]]]:
    """``(domain, env)``: a ROS domain leased for the block (the whole fixture scope) and the
    children's environment on it; nothing started with it outlives the block (:func:`reap`)."""
    with leased_domain() as d:
        try:
            yield d, child_env(tmp, d)
        finally:
            reap(tmp)


#: a bound against a hung main job only (lockstep: 100 simulated s, about 40 s of wall time on
#: an idle machine, 280 s seen at a load of 16-23)
MAIN_JOB_BOUND_S = 1100.0


@dataclass
class MainJob:
    """``scripts/run_stack.sh`` with no option: its exit code, its output (stdout and stderr)
    and ``LMG_RUNS_DIR``, under which it made its run's folder."""
    returncode: int
    text: str
    runs_dir: Path

    @property
    def out(self) -> Path:
        """The run's folder, as the script's ``output:`` line names it."""
        assert 'output: ' in self.text, self.text
        return Path(self.text.rsplit('output: ', 1)[1].splitlines()[0].strip())

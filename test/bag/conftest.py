"""Bag-test helpers: tiny bags in tmp_path, child processes killed by process group, bounded
waits."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator, Sequence

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
LIB = REPO / 'install' / 'los_mpc_guidance' / 'lib' / 'los_mpc_guidance'
FAKE_STACK = HERE / 'fake_stack.py'
GOLDEN = REPO / 'test' / 'data' / 'golden_bag'
F64_TYPE = 'std_msgs/msg/Float64'


def f64_cdr(value: float) -> bytes:
    """CDR bytes of a std_msgs/Float64 (little-endian encapsulation header + float64)."""
    import struct
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def wait_for(cond: Callable[[], bool], timeout: float, what: str, period: float = 0.05) -> None:
    """Poll ``cond`` until it holds; fail the test after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(period)
    if cond():
        return
    pytest.fail(f'timed out after {timeout} s waiting for {what}')


class Procs:
    """Child processes, each in its own session; all killed (group) at teardown."""

    def __init__(self, env: dict[str, str], logdir: Path) -> None:
        self.env = env
        self.logdir = logdir
        self.procs: list[subprocess.Popen[bytes]] = []
        self.logs: dict[int, Path] = {}

    def start(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None
              ) -> subprocess.Popen[bytes]:
        """Start ``argv`` with stdout+stderr in ``logdir/name.log``."""
        log = self.logdir / f'{name}.log'
        fh = open(log, 'wb')  # noqa: SIM115 - the child owns it
        p = subprocess.Popen(list(argv), env=env or self.env, stdout=fh,
                             stderr=subprocess.STDOUT, start_new_session=True, cwd=str(REPO))
        fh.close()
        self.procs.append(p)
        self.logs[p.pid] = log
        return p

    def log(self, p: subprocess.Popen[bytes]) -> str:
        """What the process printed so far."""
        return self.logs[p.pid].read_text(errors='replace')

    def stop(self, p: subprocess.Popen[bytes], sig: int = signal.SIGINT,
             timeout: float = 10.0) -> int:
        """Send ``sig`` to the process and wait (bounded) for it to exit; returns the code."""
        if p.poll() is None:
            p.send_signal(sig)
        try:
            return p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f'{p.args!r} did not exit within {timeout} s of signal {sig}:\n'
                        + self.log(p)[-3000:])

    def close(self) -> None:
        """Kill every process group still alive."""
        for p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    pass


@pytest.fixture
def procs(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Procs]:
    """A :class:`Procs` with the test's own ROS domain; every child killed at the end."""
    logdir = tmp_path / 'logs'
    logdir.mkdir()
    env = dict(ros_env)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    p = Procs(env, logdir)
    yield p
    p.close()


def recorder_argv(out: Path, *params: str) -> list[str]:
    """Command line of the installed recorder writing to ``out`` with ``-p`` params."""
    argv = [str(LIB / 'mcap_recorder'), '--ros-args', '-p', f'output_dir:={out}']
    for prm in params:
        argv += ['-p', prm]
    return argv


def fake_stack_argv(counts: Path, *args: str) -> list[str]:
    """Command line of the fake guidance stack."""
    return [sys.executable, str(FAKE_STACK), '--out', str(counts), *args]

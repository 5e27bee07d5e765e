"""Bag-test helpers: tiny bags in tmp_path, child processes killed by process group, bounded
waits."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Callable, Iterator, Sequence

import pytest

from lmg_install import LIB
from los_mpc_guidance.testing.processes import ProcessGroup, wait_for as shared_wait_for

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
FAKE_STACK = HERE / 'fake_stack.py'
GOLDEN = REPO / 'test' / 'data' / 'golden_bag'
F64_TYPE = 'std_msgs/msg/Float64'


def f64_cdr(value: float) -> bytes:
    """CDR bytes of a std_msgs/Float64 (little-endian encapsulation header + float64)."""
    import struct
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def wait_for(cond: Callable[[], bool], timeout: float, what: str, period: float = 0.05) -> None:
    """Poll ``cond`` until it holds; fail the test after ``timeout`` seconds (the one harness's
    bounded wait, failing as a pytest failure)."""
    try:
        shared_wait_for(cond, timeout, what, period)
    except AssertionError as err:
        pytest.fail(str(err))


class Procs(ProcessGroup):
    """Child processes, each in its own session; all stopped (group) at teardown. Started
    with the repository as their working folder."""

    def __init__(self, env: dict[str, str], logdir: Path) -> None:
        super().__init__(env, logdir, cwd=REPO)

    def start(self, name: str, argv: Sequence[str],  # type: ignore[override]
              env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
        return super().start(name, list(argv), env)

    def stop(self, p: subprocess.Popen[bytes] | str, sig: int = signal.SIGINT,  # type: ignore[override]
             timeout: float = 10.0) -> int:
        """Send ``sig`` and wait (bounded) for the exit; a process that does not exit fails the
        test with its log."""
        node = self._node(p)
        if node.popen is not None and node.popen.poll() is None:
            node._signal_group(sig)
            try:
                return node.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                log = node.log_text()[-3000:]
                node.stop(timeout=1.0)
                pytest.fail(f'{node.argv!r} did not exit within {timeout} s of signal {sig}:\n'
                            + log)
        assert node.popen is not None
        return int(node.popen.poll() or 0)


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

"""Processes for tests and benchmarks: one harness (public testing API).

- :class:`NodeProcess`: one executable in its own process group (so that ``ros2 run`` and the
  node it runs are signalled together), output appended to a log file, stopped with SIGINT, then
  SIGTERM, then SIGKILL after bounded waits.
- :class:`ProcessGroup`: named :class:`NodeProcess` es sharing an environment and a log folder;
  :meth:`ProcessGroup.close` stops them all (a fixture's teardown).
- :func:`wait_until` / :func:`wait_for`: bounded polling of a condition (``wait_for`` fails with
  a message that may be computed at the failure).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping


def wait_until(cond: Callable[[], bool], timeout: float, period: float = 0.02) -> bool:
    """Poll ``cond`` until it is true or ``timeout`` (s) has passed; returns its last value."""
    end = time.monotonic() + timeout
    while True:
        if cond():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(period)


@dataclass
class NodeProcess:
    """One node in its own process group, output to ``log``."""

    name: str
    argv: list[str]
    env: dict[str, str]
    log: Path
    popen: subprocess.Popen[bytes] | None = None
    starts: int = 0
    cwd: Path | None = None

    def start(self) -> None:
        """Start (or restart) the process; the log is appended to."""
        if self.alive():
            raise RuntimeError(f'{self.name} is already running (pid {self.pid})')
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, 'ab') as out:
            out.write(f'--- start {self.starts + 1}: {" ".join(self.argv)}\n'.encode())
            out.flush()
            self.popen = subprocess.Popen(self.argv, env=self.env, stdout=out,
                                          stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                          start_new_session=True, cwd=self.cwd)
        self.starts += 1

    @property
    def pid(self) -> int:
        """Process id (= process group id) of the current process."""
        if self.popen is None:
            raise RuntimeError(f'{self.name} was never started')
        return self.popen.pid

    def alive(self) -> bool:
        """Started and not exited."""
        return self.popen is not None and self.popen.poll() is None

    def returncode(self) -> int | None:
        """Exit code (negative: killed by that signal), None while running."""
        return None if self.popen is None else self.popen.poll()

    def _signal_group(self, sig: int) -> None:
        if self.popen is None:
            return
        try:
            os.killpg(self.popen.pid, sig)
        except ProcessLookupError:
            pass

    def kill9(self, timeout: float = 5.0) -> None:
        """SIGKILL the whole process group and reap it (bounded)."""
        self._signal_group(signal.SIGKILL)
        if self.popen is not None:
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL of the process group, each after a bounded wait;
        returns the exit code."""
        if self.popen is None:
            return None
        for sig, wait_s in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0),
                            (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self._signal_group(sig)
            self._signal_group(signal.SIGCONT)  # a stopped (SIGSTOP) process acts on it then
            try:
                self.popen.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        self._signal_group(signal.SIGKILL)  # stray children of the group, if any
        return self.popen.poll()

    def log_text(self) -> str:
        try:
            return self.log.read_text(errors='replace')
        except FileNotFoundError:
            return ''




def wait_for(cond: Callable[[], bool], timeout: float, what: str | Callable[[], str],
             poll: float = 0.02) -> None:
    """Poll ``cond`` until true; raise ``AssertionError`` after ``timeout`` s naming ``what``
    (a string, or a callable evaluated at the failure)."""
    if wait_until(cond, timeout, poll):
        return
    text = what() if callable(what) else what
    raise AssertionError(f'timed out after {timeout} s waiting for {text}')


class ProcessGroup:
    """Named processes with one environment; logs in ``log_dir/<name>.log``.

    ``start(name, argv)`` returns the ``Popen``; starting a name again (after it exited) starts a
    fresh process on the same log. ``procs`` maps names to their current ``Popen``.
    """

    def __init__(self, env: Mapping[str, str], log_dir: Path, cwd: Path | None = None) -> None:
        self.env = dict(env)
        self.cwd = cwd
        self.log_dir = Path(log_dir)
        self.nodes: dict[str, NodeProcess] = {}
        self.log_dir.mkdir(parents=True, exist_ok=True)

    @property
    def procs(self) -> dict[str, subprocess.Popen[bytes]]:
        return {n: p.popen for n, p in self.nodes.items() if p.popen is not None}

    def start(self, name: str, argv: list[str], env: Mapping[str, str] | None = None
              ) -> subprocess.Popen[bytes]:
        node = self.nodes.get(name)
        if node is None:
            node = NodeProcess(name, list(argv), dict(env or self.env),
                               self.log_dir / f'{name}.log', cwd=self.cwd)
            self.nodes[name] = node
        else:  # a restart (NodeProcess.start refuses one that still runs)
            node.argv, node.env = list(argv), dict(env or self.env)
        node.start()
        assert node.popen is not None
        return node.popen

    def _node(self, key: str | subprocess.Popen[bytes]) -> NodeProcess:
        if isinstance(key, str):
            return self.nodes[key]
        for n in self.nodes.values():
            if n.popen is key:
                return n
        raise KeyError(f'no process {key!r} in this group')

    def log(self, key: str | subprocess.Popen[bytes]) -> str:
        """What the process printed so far."""
        return self._node(key).log_text()

    def stop(self, key: str | subprocess.Popen[bytes], sig: int = signal.SIGINT,
             timeout: float = 10.0) -> int | None:
        """Send ``sig`` to the process group; SIGTERM, then SIGKILL after bounded waits.
        Returns the exit code."""
        node = self._node(key)
        if node.popen is None:
            return None
        if node.popen.poll() is None:
            node._signal_group(sig)
            try:
                node.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                return node.stop(timeout=1.0)
        return node.popen.poll()

    def close(self) -> None:
        """Stop every process still running (reverse start order)."""
        for node in reversed(list(self.nodes.values())):
            node.stop()

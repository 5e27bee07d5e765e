"""The suite's own guard (test/shared_runs.py ``reap``): a process a test started with its
child environment and left running - here a stopped one in a session of its own, as a node
that a killed ``run_stack.sh`` leaves behind - is killed when the test's domain lease ends, and
nothing else is."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

from shared_runs import child_env, reap


def test_reap_kills_only_what_was_started_with_this_tests_environment(tmp_path: Path) -> None:
    mine = subprocess.Popen(['sleep', '600'], env=child_env(tmp_path / 'a', 999),
                            start_new_session=True)
    other = subprocess.Popen(['sleep', '600'], env=child_env(tmp_path / 'b', 999),
                             start_new_session=True)
    try:
        os.kill(mine.pid, signal.SIGSTOP)
        assert reap(tmp_path / 'a') == [mine.pid]
        assert mine.wait(30) == -signal.SIGKILL
        assert other.poll() is None  # another test's process is left alone
    finally:
        for p in (mine, other):
            if p.poll() is None:
                p.kill()
                p.wait(5)

"""The recorder's exit codes through the node kit (``run_node`` with the recorder's
``exit_code``): 5 when the bag cannot be created or written, 2 for a refusal, 0 for an
interrupt while it starts."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from rclpy._rclpy_pybind11 import RCLError

from los_mpc_guidance.bag.recording import BagUnwritable
from los_mpc_guidance.errors import BagError, ParameterError
from los_mpc_guidance.nodes.recorder_io import exit_code


def _bag_error(cause: OSError) -> BagError:
    err = BagError('/x/b: cannot create the bag directory')
    err.__cause__ = cause
    return err


def test_exit_codes_of_the_recorder(capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_code(_bag_error(OSError(errno.ENOSPC, 'No space left on device'))) == 5
    err = capsys.readouterr().err
    assert 'mcap_recorder: disk full at t = 0.0 s: cannot create the bag' in err
    assert exit_code(BagUnwritable('disk full at t = 3.0 s: x')) == 5
    assert '[mcap_recorder] disk full at t = 3.0 s: x: ending the run' in capsys.readouterr().err
    assert exit_code(_bag_error(FileExistsError())) == 2   # an existing output_dir: refused
    assert exit_code(ParameterError('bad')) is None         # the kit's: refusing to start, 2
    assert exit_code(ValueError('other')) is None
    # an rcl failure once the context is shut down (Ctrl-C while it starts): an interrupt
    assert exit_code(RCLError('subscription failed')) == 0


@pytest.mark.ros
def test_an_rcl_failure_in_a_running_context_is_an_error(ros_domain_id: int) -> None:
    rclpy.init(domain_id=ros_domain_id)
    try:
        assert exit_code(RCLError('subscription failed')) is None   # the kit's: raised
    finally:
        rclpy.try_shutdown()


@pytest.mark.ros
@pytest.mark.parametrize('extra, code, line', [
    (['-p', 'output_dir:=/proc/no_such_dir/b'], 5, 'bag unwritable at t = 0.0 s'),
    (['-p', 'chunk_size_kb:=0'], 2, 'refusing to start: mcap_recorder.chunk_size_kb = 0'),
    (['-p', 'all:="no"'], 2, 'mcap_recorder.all must be a boolean'),
])
def test_main_exits_with_the_recorders_codes(ros_domain_id: int, tmp_path: Path,
                                             extra: list[str], code: int, line: str) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_LOG_DIR=str(tmp_path / 'log'),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    argv = [sys.executable, '-m', 'los_mpc_guidance.nodes.mcap_recorder', '--ros-args',
            '-p', f'output_dir:={tmp_path / "b"}', *extra]
    # generous: a refusal takes about a second; a loaded machine may take many times that
    r = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == code, r.stdout + r.stderr
    assert line in r.stdout + r.stderr and 'Traceback' not in r.stderr, r.stderr

"""Shared test set-up: DDS stays on loopback, every test gets its own ROS_DOMAIN_ID and ROS_HOME.

Layers (see README, "Tests"): test/core (ROS-free known answers, closed-loop regression),
test/nodes (in-process rclpy), test/dds (separate processes over real DDS), test/bag (MCAP).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Iterator

import pytest

from lmg_install import LIB
from shared_runs import MAIN_JOB_BOUND_S, MainJob, child_env, reap, shared_domain
from los_mpc_guidance.testing.domains import leased_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

REPO = Path(__file__).resolve().parents[1]
INSTALL_LIB = LIB
CONFIG_DIR = REPO / 'config'

def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The ``realtime`` tests last (in their collected order): in ``scripts/test.sh`` they then
    start when the other half of the suite is done or nearly so."""
    items[:] = ([i for i in items if i.get_closest_marker('realtime') is None]
                + [i for i in items if i.get_closest_marker('realtime') is not None])


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):  # type: ignore[no-untyped-def]
    """A ``realtime`` test (a free-running stack whose pace in wall time is part of what it
    checks) waits, before any of its fixtures start a stack, until the other half of the suite
    has ended: ``scripts/test.sh`` runs that half (the CPU-bound tests) alongside under an
    exclusive ``flock`` on ``$LMG_CPU_HALF_LOCK``. A run beside busy loops is still a run beside
    busy loops; what is not measured is this suite starving its own stacks. The wait is outside
    the test's protocol, so pytest-timeout's bound (a hookwrapper inside this one) does not count
    it: how long the other half takes is not this test's time."""
    lock = os.environ.get('LMG_CPU_HALF_LOCK')
    if lock and item.get_closest_marker('realtime') is not None:
        t0 = time.monotonic()
        try:
            f = open(lock)  # noqa: SIM115
        except OSError as e:
            item.stash[_LOCK_ERROR] = f'{lock}: {e}'
        else:
            with f:
                fcntl.flock(f, fcntl.LOCK_SH)  # the other half holds LOCK_EX until it exits
            waited = time.monotonic() - t0
            item.user_properties.append(('waited_for_cpu_half_s', round(waited, 1)))
            tr = item.config.pluginmanager.get_plugin('terminalreporter')
            if waited > 1.0 and tr is not None:
                tr.write_line(f'\n[{item.nodeid}: waited {waited:.0f} s for the other half of '
                              'the suite]')
    yield


_LOCK_ERROR = pytest.StashKey[str]()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    """A realtime test whose wait for the CPU-bound half could not take its lock fails."""
    err = item.stash.get(_LOCK_ERROR, None)
    if err is not None:
        # the variable says the CPU-bound half runs alongside; without its lock this test
        # would run beside it unordered, which is what the ordering exists to prevent
        pytest.fail(f'LMG_CPU_HALF_LOCK={err}: the lock cannot be opened, so this '
                    'realtime test cannot wait for the CPU-bound half of the suite; unset '
                    'LMG_CPU_HALF_LOCK to run without that ordering', pytrace=False)


@pytest.fixture
def ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test's own, leased for the test's duration (see above); the
    fixtures that start processes on it depend on it, so they are torn down first."""
    with leased_domain() as d:  # the public testing API's lease (los_mpc_guidance.testing)
        yield d


@pytest.fixture
def ros_env(tmp_path: Path, ros_domain_id: int) -> Iterator[dict[str, str]]:
    """Environment for child processes: own domain, own ROS_HOME/log dir, loopback discovery.
    Whatever the test started with it is killed at the end, before the domain's lease goes
    (:func:`shared_runs.reap`: a process left behind would meet the next test on the domain)."""
    yield child_env(tmp_path, ros_domain_id)
    left = reap(tmp_path)
    if left:
        print(f'[ros_env] killed {len(left)} process(es) the test left running: {left}')


@pytest.fixture(scope='session')
def main_job(tmp_path_factory: pytest.TempPathFactory) -> MainJob:
    """The README's main job, run once for the tests that check different properties of it
    (test/dds/test_run_end.py: its end to end outcome; test/bag/test_bag_reproduces_mu.py: its
    bag reproduces every planner decision). A test that uses it needs a timeout of
    ``MAIN_JOB_BOUND_S`` and more: whichever runs first makes the run."""
    tmp = tmp_path_factory.mktemp('main_job')
    with shared_domain(tmp) as (_, env):
        env.pop('ROS_LOG_DIR', None)  # the script's own, in the run's folder
        env['LMG_RUNS_DIR'] = str(tmp / 'runs')
        p = subprocess.Popen([str(REPO / 'scripts' / 'run_stack.sh')], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
        try:
            text, _ = p.communicate(timeout=MAIN_JOB_BOUND_S)
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
    return MainJob(p.returncode, text, tmp / 'runs')

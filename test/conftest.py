"""Shared test set-up: DDS stays on loopback, every test gets its own ROS_DOMAIN_ID and ROS_HOME.

Layers (see README, "Tests"): test/core (ROS-free known answers, closed-loop regression),
test/nodes (in-process rclpy), test/dds (separate processes over real DDS), test/bag (MCAP).
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
import time
from pathlib import Path
from typing import IO, Iterator

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

REPO = Path(__file__).resolve().parents[1]
INSTALL_LIB = REPO / 'install' / 'los_mpc_guidance' / 'lib' / 'los_mpc_guidance'
CONFIG_DIR = REPO / 'config'

# ROS_DOMAIN_ID leases. Several suites run side by side on one machine (other worktrees, CI,
# other users' work), all on loopback: two tests on the same domain see each other's nodes (a
# foreign 'autopilot' answering on stack/ready, foreign odometry and /clock), which no timing
# bound can absorb. So each test leases its domain: an exclusive flock on
# <lock dir>/<id>.lock, held for the whole test (released by the kernel if pytest dies, so no
# stale locks) and shared by every copy of this suite on the machine. The pool starts with
# 215..232, the other range that is valid on Linux (its ports stay below the ephemeral range) and
# that no copy of the suite without leases used; then 1..100, which those copies used at random.
DOMAIN_POOL = (*range(215, 233), *range(1, 101))
DOMAIN_LOCK_DIR = Path(os.environ.get('LMG_DOMAIN_LOCK_DIR',
                                      Path(tempfile.gettempdir()) / 'lmg-ros-domains'))
DOMAIN_WAIT_S = 300.0  # every id leased (hundreds of tests in parallel): wait, then fail


def lease_domain(pool: tuple[int, ...] = DOMAIN_POOL) -> tuple[int, IO[str]]:
    """``(domain id, open lock file)``: the first id of ``pool`` (from a random start within
    each range) whose lock no other test holds; close the file to release it."""
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    try:
        DOMAIN_LOCK_DIR.chmod(0o1777)  # other users' suites lease here too
    except OSError:
        pass
    rng = random.SystemRandom()
    first, rest = [d for d in pool if d >= 215], [d for d in pool if d < 215]
    order = []
    for ids in (first, rest):
        k = rng.randrange(len(ids)) if ids else 0
        order += ids[k:] + ids[:k]
    end = time.monotonic() + DOMAIN_WAIT_S
    while True:
        for d in order:
            f = open(DOMAIN_LOCK_DIR / f'{d}.lock', 'a+')  # noqa: SIM115 (held by the lease)
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            f.seek(0)
            f.truncate()
            f.write(f'{os.getpid()} {os.environ.get("PYTEST_CURRENT_TEST", "")}\n')
            f.flush()
            return d, f
        if time.monotonic() > end:
            raise RuntimeError(f'every ROS_DOMAIN_ID of the pool is leased ({DOMAIN_LOCK_DIR})')
        time.sleep(1.0)


@pytest.fixture
def ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test's own, leased for the test's duration (see above); the
    fixtures that start processes on it depend on it, so they are torn down first."""
    d, lock = lease_domain()
    try:
        yield d
    finally:
        lock.close()


@pytest.fixture
def ros_env(tmp_path: Path, ros_domain_id: int) -> Iterator[dict[str, str]]:
    """Environment for child processes: own domain, own ROS_HOME/log dir, loopback discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(ros_domain_id)
    env['ROS_HOME'] = str(tmp_path / 'ros_home')
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['OPENBLAS_NUM_THREADS'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    yield env

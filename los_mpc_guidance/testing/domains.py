"""ROS_DOMAIN_ID leases, so that test runs side by side on one machine never meet.

Several suites run side by side on one machine (other worktrees, CI, other users' work, a user's
own suite using :mod:`los_mpc_guidance.testing`), all on loopback: two tests on the same domain
see each other's nodes (a foreign 'autopilot' answering on stack/ready, foreign odometry and
/clock), which no timing bound can absorb. So each test leases its domain: an exclusive flock on
``<lock dir>/<id>.lock``, held for the whole test (released by the kernel if the process dies,
so no stale locks) and shared by every user of this module on the machine. The pool starts with
215..232, the other range that is valid on Linux (its ports stay below the ephemeral range);
then 1..100.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
import time
from pathlib import Path
from typing import IO, Iterator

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


@contextlib.contextmanager
def leased_domain(pool: tuple[int, ...] = DOMAIN_POOL) -> Iterator[int]:
    """A ROS_DOMAIN_ID leased for the duration of the block (see the module docstring)."""
    d, lock = lease_domain(pool)
    try:
        yield d
    finally:
        lock.close()

"""Fixtures of the fault and load tests (issue 5, parts 1 and 3): the stack as separate processes
over DDS on loopback, in the test's own domain, every process group killed at teardown, and an
observer node in a private context spun on a thread that is joined before its context shuts
down. The process machinery is :mod:`los_mpc_guidance.tools.stack_bench` (shared with the
benchmark).
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path
from typing import Any, Iterator

import pytest

from fault_helpers import StackFactory

from los_mpc_guidance.tools.stack_bench import Observer, Stack

# Domain ids 101..150 (the root conftest hands out 1..100): a fault test runs a whole stack for
# tens of seconds, so keep it away from the other layers' domains when sessions run side by side.
_domains = itertools.cycle(range(101, 151))
for _ in range(random.SystemRandom().randrange(50)):
    next(_domains)


@pytest.fixture
def ros_domain_id() -> int:
    """A ROS_DOMAIN_ID of this test's own, from 101..150 (overrides the root fixture)."""
    return next(_domains)


@pytest.fixture
def make_stack(ros_env: dict[str, str], ros_domain_id: int,
               tmp_path: Path) -> Iterator[StackFactory]:
    """``make_stack(params)``: a :class:`Stack` in this test's domain; every process it started
    is stopped (SIGINT, SIGTERM, SIGKILL of the process group, bounded) at teardown."""
    stacks: list[Stack] = []

    def factory(params: dict[str, dict[str, Any]] | None = None) -> Stack:
        st = Stack(ros_domain_id, tmp_path / f'stack{len(stacks)}', env=ros_env, params=params)
        stacks.append(st)
        return st

    yield factory
    for st in stacks:
        st.stop_all()


@pytest.fixture
def observer(ros_domain_id: int) -> Iterator[Observer]:
    """An :class:`Observer` of the test's domain, closed (thread joined) at teardown."""
    obs = Observer(ros_domain_id)
    yield obs
    obs.close()

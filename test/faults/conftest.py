"""Fixtures of the fault and load tests (issue 5, parts 1 and 3): the stack as separate processes
over DDS on loopback, in the test's own domain (leased by the root conftest's ``ros_domain_id``),
every process group killed at teardown, and an observer node in a private context spun on a
thread that is joined before its context shuts down. The process machinery is :mod:`los_mpc_guidance.tools.stack_bench` (shared with the
benchmark).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import pytest

from fault_helpers import StackFactory

from los_mpc_guidance.tools.stack_bench import FLOAT_TOPICS, Observer, Stack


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
    # stack/recorded too: what the recorder says it has taken (the recorder-kill test's bound)
    obs = Observer(ros_domain_id, topics=(*FLOAT_TOPICS, 'stack/recorded'))
    yield obs
    obs.close()

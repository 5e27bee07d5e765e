"""pytest plugin of los_mpc_guidance (registered as ``pytest11``: ``los_mpc_guidance``).

Fixtures, built on :mod:`los_mpc_guidance.testing`:

- ``lmg_domain``: a :class:`~los_mpc_guidance.testing.Domain` of this test's own;
- ``lmg_bag_dir``: a temporary folder for bags (a path that does not exist yet: recorders
  refuse existing ones);
- ``lmg_stack``: ``lmg_stack(duration, **kwargs)`` runs the stack in ``lmg_domain`` (see
  :func:`~los_mpc_guidance.testing.run_stack`) and returns the :class:`StackRun`;
- ``lmg_replay``: ``lmg_replay(bag, **kwargs)`` starts a replay into ``lmg_domain`` that is
  stopped at teardown, and returns the :class:`Replay`.

It also restores SIGINT's default handler when pytest starts with it ignored
(:func:`pytest_configure`).
"""

from __future__ import annotations

import contextlib
import signal
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest

from .replay import Replay, replaying
from .stack import Domain, StackRun, private_domain, run_stack


def pytest_configure(config: pytest.Config) -> None:
    """Give SIGINT back its default handler if pytest was started with it ignored.

    A suite started in the background by a non-interactive shell (``pytest &`` in a script, a CI
    runner) inherits SIGINT ignored, and so would every process it starts: a stack stopped with
    SIGINT would then run on. A Python handler here becomes the default disposition in each
    child at exec.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def lmg_domain() -> Iterator[Domain]:
    """A private ROS 2 domain (id and child environment) for this test."""
    with private_domain() as dom:
        yield dom


@pytest.fixture
def lmg_bag_dir(tmp_path: Path) -> Path:
    """Where a bag of this test goes (the folder does not exist yet)."""
    return tmp_path / 'bag'


@pytest.fixture
def lmg_stack(lmg_domain: Domain, tmp_path: Path) -> Callable[..., StackRun]:
    """``lmg_stack(duration, **run_stack_kwargs)``: run the stack in this test's domain."""
    count = [0]

    def start(duration: float, **kwargs: Any) -> StackRun:
        count[0] += 1
        kwargs.setdefault('workdir', tmp_path / f'stack{count[0]}')
        return run_stack(duration, domain=lmg_domain, **kwargs)
    return start


@pytest.fixture
def lmg_replay(lmg_domain: Domain) -> Iterator[Callable[..., Replay]]:
    """``lmg_replay(bag, **replaying_kwargs)``: a replay into this test's domain, stopped at
    teardown."""
    with contextlib.ExitStack() as es:
        def start(bag: Any, **kwargs: Any) -> Replay:
            return es.enter_context(replaying(bag, lmg_domain, **kwargs))
        yield start

"""Helpers of the fault and load tests: simulated-time parameters, bounded waits that fail with
the nodes' logs."""

from __future__ import annotations

from typing import Any, Callable

import pytest

from los_mpc_guidance.tools.stack_bench import Observer, Stack, wait_until

#: real-time factor of the simulated-time tests: the plant publishes /clock this much faster
#: than real time; timeouts and periods below are in simulated seconds
RTF = 4.0

StackFactory = Callable[..., Stack]


def sim_time_params(rtf: float = RTF, **nodes: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per-node overrides for a stack on simulated time: the plant publishes /clock at ``rtf``
    and holds time at 0 until three odometry subscribers (autopilot, planner, the
    test's observer) are there; ``nodes`` adds per node."""
    params: dict[str, dict[str, Any]] = {
        'vessel_plant': {'publish_clock': True, 'real_time_factor': float(rtf),
                         'wait_for_subscribers': 3},
        'autopilot': {'use_sim_time': True},
        'mpc_planner': {'use_sim_time': True},
        'mcap_recorder': {'use_sim_time': True},
    }
    for name, extra in nodes.items():
        params.setdefault(name, {}).update(extra)
    return params


def wait_or_fail(cond: Callable[[], bool], timeout: float, what: str | Callable[[], str],
                 stack: Stack) -> None:
    """Wait (bounded) for ``cond``; fail naming ``what`` (a string, or a callable evaluated at
    the failure), with the tail of every node's log."""
    if not wait_until(cond, timeout):
        text = what() if callable(what) else what
        pytest.fail(f'{text}: not within {timeout:.1f} s\n{stack.logs()}')


def wait_sim(obs: Observer, stack: Stack, t_sim: float, timeout: float) -> None:
    """Wait (bounded) until the plant's odometry is stamped at or after ``t_sim`` (s)."""
    wait_or_fail(lambda: obs.sim_now() >= t_sim, timeout, f'simulated time {t_sim} s', stack)


def plant_time_at(obs: Observer, stack: Stack, wall: float, timeout: float = 60.0) -> Any:
    """The plant's last odometry published at or before ``wall`` (``time.time()``; its value[3]
    is the simulated time then), by the DDS source timestamps. Waits (bounded) until the
    observer has received odometry published after ``wall``: on a loaded machine the observer
    runs behind, so its newest sample (``sim_now``) can be seconds older than the plant's."""
    wait_or_fail(lambda: (s := obs.last('odom')) is not None and s.src > wall, timeout,
                 'the observer to receive odometry published after the event', stack)
    return [s for s in obs.samples('odom') if s.src <= wall][-1]


def config_value(stack: Stack, node: str, key: str) -> Any:
    """``key`` of ``node``'s block in the stack's parameter file (dotted keys nested)."""
    import yaml
    tree = yaml.safe_load(stack.config.read_text())[node]['ros__parameters']
    for part in key.split('.'):
        tree = tree[part]
    return tree


def diag_where(obs: Observer, node: str, cond: Callable[[Any], bool],
               since: float = float('-inf')) -> Any:
    """The first diagnostics status of ``node`` received since ``since`` that meets ``cond``,
    or None."""
    for d in obs.diag(node, since):
        if cond(d):
            return d
    return None


NODES = ('vessel_plant', 'autopilot', 'mpc_planner')


def wait_running(obs: Observer, stack: Stack, timeout: float = 60.0) -> None:
    """Wait (bounded) until the planner has published mu twice, the autopilot 50 commands and
    every node its diagnostics."""
    wait_or_fail(lambda: obs.count('guidance/mu') >= 2 and obs.count('cmd/surge') >= 50
                 and all(obs.last_diag(n) is not None for n in NODES), timeout,
                 'the stack running (mu, commands, diagnostics of every node)', stack)

"""Start the stack in a test: a private ROS domain, lockstep by default, every process cleaned up.

:func:`private_domain` picks a ``ROS_DOMAIN_ID`` for this test and keeps discovery on loopback.
:func:`run_stack` starts ``vessel_plant``, ``autopilot``, ``mpc_planner`` (and the recorder) in
their own process groups, runs the given simulated time and returns the :class:`StackRun`; the
processes are stopped whatever happens - the run ends, it fails, the test is interrupted
(``KeyboardInterrupt``) - so no process is left behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import yaml

from ..errors import GuidanceError
from .domains import leased_domain
from .run import RunData, read_run

#: the stack's nodes, in start order after the recorder
NODES = ('vessel_plant', 'autopilot', 'mpc_planner')


class StackError(GuidanceError, RuntimeError):
    """The stack did not run to its end (a node died, a timeout); the message has the logs."""


@dataclass(frozen=True)
class Domain:
    """A private ROS 2 domain for one test: its id and the environment for child processes."""

    domain_id: int
    env: dict[str, str]


@contextlib.contextmanager
def private_domain(domain_id: int | None = None,
                   base_env: Mapping[str, str] | None = None) -> Iterator[Domain]:
    """A ``ROS_DOMAIN_ID`` of this test's own (leased for the block, so that no other run on
    this machine uses it: :mod:`.domains`; or ``domain_id``), loopback discovery,
    ``ROS_HOME``/``ROS_LOG_DIR`` in a temporary folder. The environment of this process is not
    changed."""
    with contextlib.ExitStack() as es:
        did = domain_id if domain_id is not None else es.enter_context(leased_domain())
        yield es.enter_context(_domain(did, base_env))


@contextlib.contextmanager
def _domain(did: int, base_env: Mapping[str, str] | None) -> Iterator[Domain]:
    with tempfile.TemporaryDirectory(prefix='lmg-domain-') as tmp:
        env = dict(os.environ if base_env is None else base_env)
        env['ROS_DOMAIN_ID'] = str(did)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                        'LOCALHOST')
        env['ROS_HOME'] = str(Path(tmp) / 'ros_home')
        env['ROS_LOG_DIR'] = str(Path(tmp) / 'ros_log')
        env['OPENBLAS_NUM_THREADS'] = '1'
        env['PYTHONUNBUFFERED'] = '1'
        yield Domain(did, env)


@dataclass(frozen=True)
class StackRun:
    """What :func:`run_stack` returns: the bag (None without the recorder), the run read from it,
    the working folder (``logs/<node>.log``, ``params/``) and the plant's exit code."""

    workdir: Path
    bag: Path | None
    run: RunData | None
    plant_exit: int | None
    logs: str

    def log(self, node: str) -> str:
        """The log of ``node``."""
        return (self.workdir / 'logs' / f'{node}.log').read_text(errors='replace')


def _params_from(params: Mapping[str, Mapping[str, Any]] | Path | str | None
                 ) -> dict[str, dict[str, Any]]:
    """Per-node overrides from a dict ``{node: {dotted.name: value}}`` or a parameter file."""
    if params is None:
        return {}
    if isinstance(params, (str, Path)):
        doc = yaml.safe_load(Path(params).read_text()) or {}
        out: dict[str, dict[str, Any]] = {}
        for node, block in doc.items():
            flat: dict[str, Any] = {}

            def walk(prefix: str, tree: Mapping[str, Any]) -> None:
                for k, v in tree.items():
                    name = f'{prefix}.{k}' if prefix else str(k)
                    if isinstance(v, Mapping):
                        walk(name, v)
                    else:
                        flat[name] = v
            walk('', (block or {}).get('ros__parameters', {}))
            out[str(node)] = flat
        return out
    return {str(k): dict(v) for k, v in params.items()}


def run_stack(duration: float, *, workdir: Path | str, domain: Domain | None = None,
              params: Mapping[str, Mapping[str, Any]] | Path | str | None = None,
              record: bool = True, lockstep: bool = True, rtf: float = 10.0,
              config: Path | None = None, timeout: float | None = None) -> StackRun:
    """Run the stack for ``duration`` simulated seconds and return the run.

    Args:
        duration: simulated seconds (the plant exits after them).
        workdir: logs, parameter overlays and the bag (``bag/``) go here.
        domain: a :func:`private_domain` (default: a new one for this call).
        params: per-node overrides ``{node: {dotted.name: value}}`` (``'/**'`` for all nodes),
            or a YAML parameter file, applied after ``config``.
        record: start the recorder (in the start barrier) and read the run from its bag.
        lockstep: lockstep (deterministic) or free-running at ``rtf``.
        config: the base parameter file (default: the installed config/guidance.yaml).
        timeout: wall seconds for the whole run (default generous: 3 s per simulated second).

    Raises:
        StackError: a node exited early or the run did not end within ``timeout``.
    """
    with contextlib.ExitStack() as es:
        dom = domain if domain is not None else es.enter_context(private_domain())
        return _run(duration, Path(workdir), dom, _params_from(params), record, lockstep, rtf,
                    config, timeout)


def _run(duration: float, workdir: Path, dom: Domain, params: dict[str, dict[str, Any]],
         record: bool, lockstep: bool, rtf: float, config: Path | None,
         timeout: float | None) -> StackRun:
    # (imported here: stack_bench uses this package's process harness)
    from ..tools.stack_bench import RECORDER, Stack, default_config
    workdir.mkdir(parents=True, exist_ok=True)
    bag = workdir / 'bag' if record else None
    names = ([RECORDER] if record else []) + list(NODES)
    ready = ','.join(n for n in names if n != 'vessel_plant')
    base: dict[str, dict[str, Any]] = {
        '/**': {'use_sim_time': True},
        'vessel_plant': {'use_sim_time': False, 'publish_clock': True,
                         'duration': float(duration), 'wait_timeout': 60.0}}
    if lockstep:
        base['/**']['lockstep.enabled'] = True
        base['vessel_plant']['wait_for_ready'] = ready
    else:
        base['vessel_plant']['real_time_factor'] = float(rtf)
        base['vessel_plant']['wait_for_ready'] = ready
    if bag is not None:
        base[RECORDER] = {'output_dir': str(bag)}
    for node, p in params.items():
        base.setdefault(node, {}).update(p)
    stack = Stack(dom.domain_id, workdir, config or default_config(), env=dom.env, params=base)
    limit = timeout if timeout is not None else 3.0 * duration + 90.0
    code: int | None = None
    try:
        for n in names:
            stack.start(n)
        plant = stack['vessel_plant']
        end = time.monotonic() + limit
        while plant.alive():
            dead = [n for n in stack.dead() if n != 'vessel_plant']
            if dead:
                raise StackError(f'{", ".join(dead)} exited early\n{stack.logs()}')
            if time.monotonic() > end:
                raise StackError(f'the run did not end within {limit:.0f} s\n{stack.logs()}')
            time.sleep(0.1)  # polling the process (bounded by the timeout above)
        code = plant.returncode()
        if code != 0:
            raise StackError(f'vessel_plant exited with {code}\n{stack.logs()}')
    finally:
        stack.stop_all()  # also on failure and KeyboardInterrupt: nothing is left behind
    logs = stack.logs()
    run = read_run(bag) if bag is not None else None
    return StackRun(workdir, bag, run, code, logs)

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
from ..runend import cut_line, cut_reason, plant_cut, plant_span, reached
from .domains import leased_domain
from .run import RunData, read_run

#: the stack's nodes, in start order after the recorder
NODES = ('vessel_plant', 'autopilot', 'mpc_planner')


class StackError(GuidanceError, RuntimeError):
    """The run was cut (it did not simulate its ``duration``: the plant's lockstep watchdog, a
    node's exit, the caller's ``timeout``). The message starts with the run-cut line
    (``run cut at t = T of D s: why``, :mod:`los_mpc_guidance.runend`), then the logs; ``cut``
    is that line, ``span`` the simulated time reached (None if unknown)."""

    def __init__(self, cut: str, logs: str = '', span: float | None = None) -> None:
        super().__init__(cut + ('\n' + logs if logs else ''))
        self.cut = cut
        self.span = span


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
        yield es.enter_context(_domain(did, base_env, leased=domain_id is None))


@contextlib.contextmanager
def _domain(did: int, base_env: Mapping[str, str] | None, leased: bool = False
            ) -> Iterator[Domain]:
    with tempfile.TemporaryDirectory(prefix='lmg-domain-') as tmp:
        env = dict(os.environ if base_env is None else base_env)
        env['ROS_DOMAIN_ID'] = str(did)
        if leased:  # this process holds the lease for its children (scripts/run_stack.sh)
            env['LMG_DOMAIN_LEASED'] = str(did)
        else:
            env.pop('LMG_DOMAIN_LEASED', None)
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
        timeout: a wall-clock bound for the whole run, s. Default None: no bound - a lockstep
            run goes on as long as its nodes answer (the plant's watchdog cuts a run no node
            answers for ``lockstep.timeout`` s), a free-running one until the plant has
            simulated ``duration``; a run the bound ends is a cut run (``StackError``).

    Raises:
        StackError: the run was cut: the plant's watchdog, a node's exit, ``timeout``, or the
            plant ended short of ``duration``; the message starts with the run-cut line.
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
    code: int | None = None
    try:
        for n in names:
            stack.start(n)
        plant = stack['vessel_plant']
        end = None if timeout is None else time.monotonic() + timeout
        why = ''
        while plant.alive():
            dead = [n for n in stack.dead() if n != 'vessel_plant']
            if dead:
                # a node that cut the run itself (the autopilot's watch on a stopped plant)
                # says why; the others by their exit
                why = ', '.join(cut_reason(plant_cut(stack[n].log_text()) or '')
                                if plant_cut(stack[n].log_text()) else
                                f'{n} exited (exit {stack[n].returncode()})' for n in dead)
                break
            if end is not None and time.monotonic() > end:
                why = f'the caller\'s timeout of {timeout:g} s (wall) ran out'
                break
            time.sleep(0.1)  # polling the process: the run's end is the plant's exit
        stack.stop_all()  # the plant, stopped by SIGINT, writes the simulated time it reached
        log = stack['vessel_plant'].log_text()
        span = plant_span(log)
        if why:
            raise StackError(cut_line(span, duration, why), stack.logs(), span)
        code = plant.returncode()
        if code != 0:
            raise StackError(plant_cut(log) or cut_line(span, duration,
                                                         f'vessel_plant exited with {code}'),
                             stack.logs(), span)
        if not reached(span, duration):
            raise StackError(cut_line(span, duration, 'vessel_plant ended short of its '
                                      'duration'), stack.logs(), span)
    finally:
        stack.stop_all()  # also on failure and KeyboardInterrupt: nothing is left behind
    logs = stack.logs()
    run = read_run(bag) if bag is not None else None
    return StackRun(workdir, bag, run, code, logs)

"""Run a campaign on ``dask.distributed``: a LocalCluster on this machine, or a scheduler.

:func:`run_campaign` opens the output folder (:class:`~.store.Store`: resume, or refuse another
spec's folder), expands the spec, submits every scenario not done yet as one task
(:func:`~.scenario.run_scenario`) and writes each row as its task completes. Faults:

- a scenario that raises is a row with ``status = error`` (inside run_scenario); the
  campaign goes on;
- a worker killed mid-campaign: its nanny starts a new one and the scheduler runs the killed
  worker's tasks again elsewhere (a task that kills ``distributed.scheduler.allowed-failures``
  workers in a row comes back as ``KilledWorker`` and is recorded as that scenario's error);
- an interrupted campaign (Ctrl-C, kill): the rows written so far are on disk; the same
  command again skips them.

The local cluster listens on the loopback interface only (scheduler, workers, nannies, the
scheduler's HTTP server on a free port) and has no dashboard.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from ..errors import CampaignError
from .scenario import ScenarioOutcome, check_engine, row_columns, run_scenario
from .spec import CampaignSpec, Scenario
from .store import Store

LOOPBACK = '127.0.0.1'


@dataclass
class CampaignReport:
    """What one invocation did: scenarios in the spec (or the limit), skipped as done, run now,
    errors among them, wall time and workers."""

    out: Path
    total: int
    skipped: int
    ran: int = 0
    errors: int = 0
    wall_s: float = 0.0
    workers: int = 0
    interrupted: bool = False
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def runs_per_s(self) -> float | None:
        return self.ran / self.wall_s if self.ran and self.wall_s > 0 else None


def _task(scenario: Scenario, spec: CampaignSpec, engine: str) -> ScenarioOutcome:
    """The task a worker runs: one scenario (module-level, so it pickles by reference)."""
    return run_scenario(spec, scenario, engine)


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else \
        (os.cpu_count() or 1)


@contextlib.contextmanager
def connect(scheduler: str | None = None, n_workers: int | None = None,
            silence_logs: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: to ``scheduler`` if given, else to a new LocalCluster of
    ``n_workers`` single-threaded worker processes on 127.0.0.1 (default: one per core).
    ``silence_logs``: the workers' log level (LocalCluster's option; default its own)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    n = n_workers if n_workers is not None else default_workers()
    if n < 1:
        raise CampaignError(f'--workers = {n} must be >= 1')
    # the workers inherit OPENBLAS_NUM_THREADS=1 (scripts/env.sh): one thread each
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    # no dashboard; the scheduler's HTTP server (health, metrics) on a free loopback port
    extra = {} if silence_logs is None else {'silence_logs': silence_logs}
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host=LOOPBACK,
                           dashboard_address=None, worker_dashboard_address=None,
                           scheduler_kwargs={'dashboard': False,
                                             'dashboard_address': f'{LOOPBACK}:0'}, **extra)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            # workers first, then the scheduler (closing the scheduler under running workers
            # makes each log a failed heartbeat)
            with contextlib.suppress(Exception):
                client.retire_workers(close_workers=True)
            client.close()
    finally:
        cluster.close()


class _Progress:
    """Scenarios done, failed, rate and time left: a tqdm bar on a terminal, a line every
    ``every_s`` seconds otherwise (logs)."""

    def __init__(self, total: int, initial: int, enabled: bool, failed: int = 0) -> None:
        self.enabled = enabled
        self.failed = failed
        self.bar = None
        if enabled:
            from tqdm import tqdm
            tty = sys.stderr.isatty()
            self.bar = tqdm(total=total, initial=initial, unit='run', file=sys.stderr,
                            dynamic_ncols=True, mininterval=0.5 if tty else 10.0,
                            desc='scenarios', smoothing=0.05)
            self.bar.set_postfix(failed=failed, refresh=False)

    def update(self, error: bool) -> None:
        if error:
            self.failed += 1
        if self.bar is not None:
            if error:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_campaign(spec: CampaignSpec, out: Path, *, scheduler: str | None = None,
                 n_workers: int | None = None, limit: int | None = None,
                 progress: bool = True, client: Any = None,
                 on_row: Callable[[int, Any], None] | None = None,
                 summarise: bool = True, retry_errors: bool = False) -> CampaignReport:
    """Run the scenarios of ``spec`` (its first ``limit``) not yet in ``out`` and write them.

    ``client``: an existing ``distributed.Client`` (else :func:`connect`). ``on_row(n, client)``
    is called after each row written (tests use it to kill a worker mid-campaign).
    ``retry_errors``: the scenarios recorded as errors run again (their rows are removed first).

    Raises:
        CampaignError: the folder holds another spec, the engine is not available.
        KeyboardInterrupt: after closing the cluster; the rows written so far stay.
    """
    check_engine(spec.engine)
    store = Store(out, spec, row_columns(spec))
    if retry_errors:
        store.drop_errors()
    scenarios = spec.scenarios(limit)
    done = store.done()
    pending = [s for s in scenarios if s.id not in done]
    report = CampaignReport(out=Path(out), total=len(scenarios), skipped=len(scenarios) -
                            len(pending))
    t0 = time.perf_counter()
    if pending:
        errors_before = sum(1 for s in scenarios if done.get(s.id) == 'error')
        bar = _Progress(len(scenarios), report.skipped, progress, errors_before)
        try:
            if client is not None:
                report.workers = len(client.scheduler_info()['workers'])
                _run(client, spec, pending, store, report, bar, on_row)
            else:
                with connect(scheduler, n_workers) as cl:
                    report.workers = len(cl.scheduler_info()['workers'])
                    _run(cl, spec, pending, store, report, bar, on_row)
        except KeyboardInterrupt:
            report.interrupted = True
            bar.close()
            report.wall_s = time.perf_counter() - t0
            if summarise:  # over the rows written so far
                from .summary import write_summary
                report.summary = write_summary(store, spec, scenarios, report)
            raise
        finally:
            bar.close()
            report.wall_s = time.perf_counter() - t0
    if summarise:
        from .summary import write_summary
        report.summary = write_summary(store, spec, scenarios, report)
    return report


def _run(client: Any, spec: CampaignSpec, pending: list[Scenario], store: Store,
         report: CampaignReport, bar: _Progress,
         on_row: Callable[[int, Any], None] | None) -> None:
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    try:  # workers that cannot import the package would turn every scenario into an error
        client.submit(_probe, pure=False).result()
    except Exception as err:  # noqa: BLE001 - any failure here means the cluster cannot run it
        raise CampaignError(f'the cluster\'s workers cannot run los_mpc_guidance: '
                            f'{type(err).__name__}: {err}') from err
    tag = spec.digest()[:12]
    by_key = {f'lmg-{tag}-{s.id}': s for s in pending}
    futures = client.map(_task, pending, spec=spec, engine=spec.engine, key=list(by_key),
                         pure=False)
    try:
        for fut in as_completed(futures):
            sc = by_key[fut.key]
            try:
                outcome = fut.result()
            except KilledWorker as err:
                outcome = _error_outcome(sc, f'KilledWorker: {err}')
            except Exception as err:  # noqa: BLE001 - a task that could not run is a row
                outcome = _error_outcome(sc, f'{type(err).__name__}: {err}')
            fut.release()
            error = outcome.row['status'] != 'ok'
            if store.append(outcome.row, outcome.trace):
                report.ran += 1
                report.errors += int(error)
                bar.update(error)
                if on_row is not None:
                    on_row(report.ran, client)
    finally:
        client.cancel([f for f in futures if not f.done()])


def _error_outcome(sc: Scenario, message: str) -> ScenarioOutcome:
    from .scenario import RESULT_KEYS
    row: dict[str, Any] = {'id': sc.id, 'index': sc.index, **sc.as_dict()}
    row.update({k: None for k in RESULT_KEYS})
    row.update(status='error', error=message, converged=False)
    return ScenarioOutcome(row)


def measure_overhead(client: Any, n: int = 2000) -> dict[str, float]:
    """Dask's cost per task on ``client``: ``n`` tasks that do nothing, submitted and gathered
    as a campaign does (map + as_completed). Returns tasks/s and ms per task."""
    from distributed import as_completed

    t0 = time.perf_counter()
    futures = client.map(_noop, range(n), pure=False)
    for _ in as_completed(futures):
        pass
    wall = time.perf_counter() - t0
    return {'tasks': float(n), 'wall_s': wall, 'tasks_per_s': n / wall,
            'ms_per_task': 1e3 * wall / n,
            'workers': float(len(client.scheduler_info()['workers']))}


def _probe() -> str:
    """What a worker must be able to do before it gets scenarios: import the runner."""
    import los_mpc_guidance.campaign.scenario as sc
    return sc.__name__


def _noop(i: int) -> int:
    return i

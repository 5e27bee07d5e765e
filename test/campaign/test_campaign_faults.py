"""The campaign faults and options the README calls tested ("Campaigns", "Faults"): a scenario
that kills every worker it runs on (``KilledWorker``), a cluster whose workers cannot import the
package (the probe), SIGTERM to the command (exit 130), ``--check``, ``--limit`` resumed through
the command, ``--overhead``. Tiny specs of 10-s runs at dt = 0.01 s with a constant Delta (no
MPC: the fastest runs; what is checked is the campaign machinery)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import cloudpickle
import pytest
import yaml
from distributed.diagnostics.plugin import WorkerPlugin

from los_mpc_guidance.campaign.runner import connect, run_campaign
from los_mpc_guidance.campaign.scenario import row_columns
from los_mpc_guidance.campaign.spec import parse_spec
from los_mpc_guidance.campaign.store import Store
from los_mpc_guidance.errors import CampaignError

# the worker plugins below travel to the workers by value (the workers cannot import this file)
cloudpickle.register_pickle_by_value(sys.modules[__name__])

TINY: dict[str, Any] = {
    'name': 'tiny', 'seed': 5,
    'base': {'sim': {'duration': 10.0, 'dt': 0.01}},
    'grid': {'delta_mode': ['constant']},
    'random': {'n': 4, 'factors': {'y0': {'uniform': [-5.0, 5.0]}}},
}


def _ids(out: Path) -> list[str]:
    path = out / 'results.csv'
    if not path.exists():
        return []
    with path.open() as f:
        return [r['id'] for r in csv.DictReader(f)]


def _cli(spec_path: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, '-m', 'los_mpc_guidance.tools.campaign', str(spec_path), '--out',
            str(out), '--workers', '1', '--quiet', *extra]


@pytest.fixture
def spec_file(tmp_path: Path) -> Path:
    p = tmp_path / 'tiny.yaml'
    p.write_text(yaml.safe_dump(TINY))
    return p


class KillOnFirst(WorkerPlugin):
    """On every worker (also those the nanny starts later): the scenario of index 0 writes a
    line to ``log`` and kills its worker process."""

    def __init__(self, log: str) -> None:
        self.log = log

    def setup(self, worker: Any) -> None:
        import los_mpc_guidance.campaign.runner as runner
        task, log = runner._task, self.log  # noqa: SLF001

        def killing(scenario: Any, spec: Any, engine: str) -> Any:
            if scenario.index == 0:
                with open(log, 'a') as f:
                    f.write(f'{os.getpid()}\n')
                os._exit(9)
            return task(scenario, spec, engine)
        runner._task = killing  # noqa: SLF001


def test_a_scenario_that_kills_its_workers_is_recorded_as_killed_worker(tmp_path: Path) -> None:
    """The scenario is given to a new worker after each kill; dask gives up after
    ``distributed.scheduler.allowed-failures`` = 3 retries, i.e. at the fourth killed worker,
    and the row says ``KilledWorker``. One scenario only: dask counts a death against every
    task the dead worker held, so queued scenarios would share the kills."""
    import dask
    log = tmp_path / 'kills.txt'
    spec = parse_spec(dict(TINY, random={'n': 1, 'factors': TINY['random']['factors']}))
    with connect(n_workers=1) as cl:
        cl.register_plugin(KillOnFirst(str(log)), name='kill-on-first')
        report = run_campaign(spec, tmp_path / 'k', client=cl, progress=False)
    allowed = dask.config.get('distributed.scheduler.allowed-failures')
    kills = log.read_text().split()
    assert len(kills) == len(set(kills)) == allowed + 1 == 4  # four workers, each once
    rows = Store(tmp_path / 'k', spec, row_columns(spec)).rows()
    assert [r['id'] for r in rows] == [spec.scenarios()[0].id]
    assert rows[0]['status'] == 'error' and rows[0]['error'].startswith('KilledWorker'), rows
    assert (report.ran, report.errors) == (1, 1)


class NoPackage(WorkerPlugin):
    """Workers on which the probe's import of the package fails (as on a worker without it)."""

    def setup(self, worker: Any) -> None:
        import los_mpc_guidance.campaign.runner as runner

        def probe() -> str:
            raise ModuleNotFoundError("No module named 'los_mpc_guidance'")
        runner._probe = probe  # noqa: SLF001


def test_workers_that_cannot_import_the_package_stop_the_campaign_before_any_row(
        tmp_path: Path) -> None:
    with connect(n_workers=1) as cl:
        cl.register_plugin(NoPackage(), name='no-package')
        with pytest.raises(CampaignError, match=r"the cluster's workers cannot run "
                                                r'los_mpc_guidance: ModuleNotFoundError'):
            run_campaign(parse_spec(TINY), tmp_path / 'p', client=cl, progress=False)
    assert _ids(tmp_path / 'p') == []  # not four rows of the same ImportError


def test_sigterm_stops_the_command_with_130_and_the_rows_kept(spec_file: Path,
                                                              tmp_path: Path) -> None:
    doc = dict(TINY, random={'n': 20, 'factors': TINY['random']['factors']},
               base={'sim': {'duration': 30.0, 'dt': 0.01}})
    spec_file.write_text(yaml.safe_dump(doc))
    out = tmp_path / 't'
    proc = subprocess.Popen(_cli(spec_file, out), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        end = time.monotonic() + 120.0  # a bound on the wait only (the cluster's start, loaded)
        while len(_ids(out)) < 2 and proc.poll() is None and time.monotonic() < end:
            time.sleep(0.1)
        assert proc.poll() is None and len(_ids(out)) >= 2, 'two rows while it runs'
        os.kill(proc.pid, signal.SIGTERM)  # the command only, not its group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert 'run the same command to resume' in err
    kept = _ids(out)
    assert 2 <= len(kept) < 20 and len(set(kept)) == len(kept)
    assert (out / 'summary.md').exists()


def test_check_validates_and_counts_and_runs_nothing(spec_file: Path, tmp_path: Path) -> None:
    r = subprocess.run(_cli(spec_file, tmp_path / 'c', '--check', '--limit', '3'),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "spec 'tiny'" in r.stderr and '4 scenarios (1 grid points x 4 samples), running 3' \
        in r.stderr, r.stderr
    assert not (tmp_path / 'c').exists()


def test_limit_resumes_through_the_command(spec_file: Path, tmp_path: Path) -> None:
    out = tmp_path / 'l'
    first = subprocess.run(_cli(spec_file, out, '--limit', '2'), capture_output=True, text=True,
                           timeout=300)
    assert first.returncode == 0, first.stderr
    assert '0 skipped as done, 2 run (0 failed)' in first.stdout
    assert sorted(_ids(out)) == ['5-000000', '5-000001']  # the first two samples
    more = subprocess.run(_cli(spec_file, out, '--limit', '4'), capture_output=True, text=True,
                          timeout=300)
    assert more.returncode == 0, more.stderr
    assert '2 skipped as done, 2 run (0 failed)' in more.stdout
    assert sorted(_ids(out)) == [f'5-{i:06d}' for i in range(4)]


def test_overhead_measures_empty_tasks_and_exits(spec_file: Path, tmp_path: Path) -> None:
    r = subprocess.run(_cli(spec_file, tmp_path / 'o', '--overhead', '60'), capture_output=True,
                       text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout.strip().splitlines()[-1])
    assert m['tasks'] == 60.0 and m['workers'] == 1.0
    assert m['tasks_per_s'] == pytest.approx(60.0 / m['wall_s'])
    assert m['ms_per_task'] == pytest.approx(1e3 * m['wall_s'] / 60.0)
    assert not (tmp_path / 'o').exists()  # no campaign: nothing written

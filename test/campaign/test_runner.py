"""Campaigns end to end on dask.distributed LocalClusters (loopback only): the table, the
summary and figures, a failing scenario recorded, the same row on every worker, a worker killed
mid-campaign, an interrupted campaign resumed, another spec refused. Small: 10-s runs at
dt = 0.01 s (a few hundredths of a second each)."""

from __future__ import annotations

import copy
import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

from los_mpc_guidance.campaign.runner import connect, run_campaign
from los_mpc_guidance.campaign.scenario import (TIMING_KEYS, is_deterministic_equal,
                                                row_columns, run_scenario)
from los_mpc_guidance.campaign.spec import parse_spec
from los_mpc_guidance.campaign.store import Store
from los_mpc_guidance.errors import CampaignError

SMALL: dict[str, Any] = {
    'name': 'small', 'seed': 11,
    'base': {'sim': {'duration': 10.0, 'dt': 0.01}},
    'grid': {'delta_mode': ['mpc', 'constant']},
    'random': {'n': 4, 'factors': {'y0': {'uniform': [-5.0, 5.0]},
                                   'psi0': {'uniform': [-3.0, 3.0]},
                                   'delta0': {'uniform': [3.2, 10.0]}}},
    'traces': {'count': 4},
}


def small(n: int = 4, **changes: Any) -> dict[str, Any]:
    doc = copy.deepcopy(SMALL)
    doc['random']['n'] = n
    doc.update(changes)
    return doc


def read_ids(out: Path) -> list[str]:
    with (out / 'results.csv').open() as f:
        return [r['id'] for r in csv.DictReader(f)]


@pytest.fixture(scope='module')
def client() -> Iterator[Any]:
    with connect(n_workers=2) as c:
        yield c


def test_the_local_cluster_listens_on_loopback_only(client: Any) -> None:
    info = client.scheduler_info()
    assert info['address'].startswith('tcp://127.0.0.1:')
    assert len(info['workers']) == 2
    for addr, w in info['workers'].items():
        assert addr.startswith('tcp://127.0.0.1:'), addr
        assert w['nthreads'] == 1
    import psutil
    pids = set(client.run(os.getpid).values()) | {client.cluster.scheduler.__class__ and os.getpid()}
    listening = [c.laddr for c in psutil.net_connections('inet')
                 if c.status == psutil.CONN_LISTEN and c.pid in pids]
    assert listening and all(a.ip == '127.0.0.1' for a in listening), listening
    pids = client.run(os.getpid)
    assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()  # processes


def test_a_small_campaign_end_to_end(client: Any, tmp_path: Path) -> None:
    # one scenario that raises inside the run: a plant whose rudder is 400 times the model's
    # spins up at once, and the autopilot's plausibility gate refuses its odometry
    doc = small(3)
    doc['grid'] = {'delta_mode': ['mpc', 'constant'], 'mismatch.n_delta': [1.0, 400.0]}
    spec = parse_spec(doc)
    report = run_campaign(spec, tmp_path / 'c', client=client, progress=False)
    assert (report.total, report.ran, report.skipped) == (12, 12, 0)
    rows = Store(tmp_path / 'c', spec, row_columns(spec)).rows()
    assert sorted(r['id'] for r in rows) == [s.id for s in spec.scenarios()]
    bad = [r for r in rows if r['mismatch.n_delta'] == 400.0]
    good = [r for r in rows if r['mismatch.n_delta'] == 1.0]
    assert all(r['status'] == 'error' and r['error'].startswith('InputError: implausible')
               for r in bad)
    assert report.errors == len(bad) == 6
    assert all(r['status'] == 'ok' and r['constraint_violations_at_steps'] in (0, None)
               for r in good)
    assert all(isinstance(r['iae_m_s'], float) for r in good)
    mpc = [r for r in good if r['delta_mode'] == 'mpc']
    assert all(r['constraint_violations_at_samples'] == 0 and r['mpc_samples'] == 10 for r in mpc)
    s = report.summary
    assert set(s['groups']) == {f'delta_mode={m}, mismatch.n_delta={f}' for m in ('mpc', 'constant')
                                for f in (1.0, 400.0)}
    g = s['groups']['delta_mode=mpc, mismatch.n_delta=400.0']
    assert g['errors'] == 3 and g['converged_fraction'] == 0.0
    for name in ('summary.json', 'summary.md', 'yp_plane.png', 'settle_times.png',
                 'convergence.png'):
        assert (tmp_path / 'c' / name).stat().st_size > 0, name
    assert len(list((tmp_path / 'c' / 'traces').glob('*.npz'))) == 2  # index < 4, ok runs
    # the same command again: everything is done, nothing runs, and every row stays as it was
    # (the whole results file, byte for byte: ids, order and values)
    before = (tmp_path / 'c' / 'results.csv').read_bytes()
    again = run_campaign(spec, tmp_path / 'c', client=client, progress=False)
    assert (again.ran, again.skipped) == (0, 12)
    assert (tmp_path / 'c' / 'results.csv').read_bytes() == before, 'rows changed on a re-run'
    # --retry-errors: the failed scenarios run again (and fail again), each still once
    retried = run_campaign(spec, tmp_path / 'c', client=client, progress=False,
                           retry_errors=True)
    assert (retried.ran, retried.errors, retried.skipped) == (6, 6, 6)
    assert sorted(read_ids(tmp_path / 'c')) == [s.id for s in spec.scenarios()]
    # another spec into the same folder is refused, naming the folder
    with pytest.raises(CampaignError, match='holds the results of another spec'):
        run_campaign(parse_spec(small(3, seed=12)), tmp_path / 'c', client=client,
                     progress=False)


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[:8] == b'\x89PNG\r\n\x1a\n', path
    return int.from_bytes(head[16:20], 'big'), int.from_bytes(head[20:24], 'big')


# drawing the panels takes most of this test (matplotlib's Agg; the 12 runs are short): 40 panels
# drawn three times took 90-170 s beside the rest of a shared 2-core machine at a load of 20,
# room beyond the default 300 s
@pytest.mark.timeout(900)
def test_a_12_point_grid_writes_every_figure_as_small_multiples(
        client: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """More grid points than the 10 colours of tab10 and than MAX_LEGEND: every figure is
    written, one panel per group on an about square grid (4 columns x 3 rows for 12), and a
    grid beyond MAX_PANELS shows its first MAX_PANELS groups. (12 groups take every branch that
    40 do; panel_grid's answer for 40 and more: test_the_panel_grid_and_the_group_colours.)"""
    from los_mpc_guidance.campaign import summary
    doc = small(1)
    doc['base'] = {'sim': {'duration': 2.0, 'dt': 0.01}}
    doc['grid'] = {'delta_mode': ['constant'], 'y0': [-4.0, -2.0, -1.0, 1.0, 2.0, 4.0],
                   'delta0': [3.5, 8.0]}
    doc['random'] = {'n': 1, 'factors': {'psi0': {'uniform': [-1.0, 1.0]}}}
    spec = parse_spec(doc)
    out = tmp_path / 'g'
    report = run_campaign(spec, out, client=client, progress=False)
    assert (report.total, report.ran, report.errors) == (12, 12, 0)
    assert len(report.summary['groups']) == 12
    assert 12 > summary.MAX_LEGEND  # settle_times.png: a colour bar, not a legend
    dpi = 110  # write_figures' savefig dpi; 4.2 x 3.6 in per panel beyond 4 panels
    assert summary.panel_grid(12) == (3, 4)
    for name in ('yp_plane.png', 'convergence.png'):  # convergence: y0 and psi0 are factors
        assert _png_size(out / name) == (round(4.2 * 4 * dpi), round(3.6 * 3 * dpi)), name
    assert _png_size(out / 'settle_times.png') == (11 * dpi, round(4.2 * dpi))
    # a cap of 6 panels: the first 6 groups on 2 x 3
    monkeypatch.setattr(summary, 'MAX_PANELS', 6)
    for name in ('yp_plane.png', 'convergence.png', 'settle_times.png'):
        (out / name).unlink()
    summary.write_summary(Store(out, spec, row_columns(spec)), spec, spec.scenarios())
    for name in ('yp_plane.png', 'convergence.png'):
        assert _png_size(out / name) == (round(4.2 * 3 * dpi), round(3.6 * 2 * dpi)), name
    assert (out / 'settle_times.png').stat().st_size > 0


def test_the_panel_grid_and_the_group_colours() -> None:
    from los_mpc_guidance.campaign.summary import group_colours, panel_grid
    assert [panel_grid(n) for n in (1, 2, 4, 5, 9, 10, 40, 64)] == [
        (1, 1), (1, 2), (1, 4), (2, 3), (3, 3), (3, 4), (6, 7), (8, 8)]
    for n in (3, 10, 11, 40):
        names = [f'g{i}' for i in range(n)]
        c = group_colours(names)
        assert len(set(c.values())) == n  # a colour of its own for every group


def test_a_campaign_on_an_existing_scheduler(client: Any, tmp_path: Path) -> None:
    """--scheduler ADDRESS: a client of its own to a running cluster (here the fixture's)."""
    spec = parse_spec(small(1))
    report = run_campaign(spec, tmp_path / 's', scheduler=client.scheduler.address,
                          progress=False)
    assert (report.ran, report.errors, report.workers) == (2, 0, 2)
    assert sorted(read_ids(tmp_path / 's')) == [s.id for s in spec.scenarios()]


def test_the_same_scenario_gives_the_same_row_on_every_worker(client: Any) -> None:
    spec = parse_spec(small(1))
    sc = spec.scenarios()[0]  # the MPC run
    here = run_scenario(spec, sc).row
    workers = list(client.scheduler_info()['workers'])
    rows = [client.submit(run_scenario, spec, sc, workers=[w], pure=False).result().row
            for w in workers]
    assert len({r['worker'] for r in rows}) == 2
    for r in rows:
        assert r['status'] == 'ok'
        assert is_deterministic_equal(r, here), {k: (r[k], here[k]) for k in r
                                                 if r[k] != here[k] and k not in TIMING_KEYS}
    assert here['settling_time_0.05_s'] is None or isinstance(here['settling_time_0.05_s'], float)


def test_a_worker_killed_mid_campaign_loses_nothing(tmp_path: Path) -> None:
    spec = parse_spec(small(8, base={'sim': {'duration': 20.0, 'dt': 0.01}}))
    killed: list[int] = []

    def kill_one(n: int, cl: Any) -> None:
        if n == 2 and not killed:
            pids = cl.run(os.getpid)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    with connect(n_workers=2) as cl:
        report = run_campaign(spec, tmp_path / 'k', client=cl, progress=False, on_row=kill_one)
        after = set(cl.run(os.getpid).values())
    assert killed and killed[0] not in after  # the nanny started another worker
    ids = read_ids(tmp_path / 'k')
    assert sorted(ids) == [s.id for s in spec.scenarios()]  # every scenario, exactly once
    assert report.errors == 0 and report.ran == 16
    rows = Store(tmp_path / 'k', spec, row_columns(spec)).rows()
    assert all(r['status'] == 'ok' for r in rows)


def test_an_interrupted_campaign_resumes_where_it_stopped(tmp_path: Path) -> None:
    import yaml

    doc = small(10, base={'sim': {'duration': 30.0, 'dt': 0.01}})
    spec_path = tmp_path / 'spec.yaml'
    spec_path.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'r'
    cmd = [sys.executable, '-m', 'los_mpc_guidance.tools.campaign', str(spec_path), '--out',
           str(out), '--workers', '1', '--quiet']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            if (out / 'results.csv').exists() and len(read_ids(out)) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail(f'the campaign ended early: {proc.communicate()}')
            time.sleep(0.1)
        else:
            pytest.fail('no 3 rows within 120 s')
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole foreground group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert 'run the same command to resume' in err
    first = read_ids(out)
    assert 3 <= len(first) < 20
    # a line cut short by a harder kill is dropped on the next open
    with (out / 'results.csv').open('a') as f:
        f.write('11-000019,19,constant,0.1')
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f'{len(first)} skipped as done, {20 - len(first)} run (0 failed)' in done.stdout
    ids = read_ids(out)
    assert ids[:len(first)] == first
    assert sorted(ids) == sorted(f'11-{i:06d}' for i in range(20))  # each exactly once

"""The search end to end on a loopback LocalCluster (2 single-threaded workers): small specs
(one or two scenarios, 30-50 simulated s, 2-4 trials, the compiled engine)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Iterator

import pytest

from los_mpc_guidance.tools.tune import main
from los_mpc_guidance.tuning.report import TIMING_COLUMNS, write_report
from los_mpc_guidance.tuning.search import connect, run_search
from los_mpc_guidance.tuning.spec import Weights, parse_spec

SPEC: dict[str, Any] = {
    'duration': 50.0,  # the paper's weights settle y(0) = 1 m at 42.5 s
    'scenarios': [{'name': 'near', 'y0': 1.0},
                  {'name': 'away', 'y0': -0.5, 'psi_rel0': -0.3}],
    'study': {'trials': 4, 'seed': 11, 'population': 2, 'in_flight': 2},
}


@pytest.fixture(scope='module')
def client() -> Iterator[Any]:
    with connect(n_workers=2) as c:
        yield c


def read(path: Path) -> list[dict[str, str]]:
    with path.open(newline='') as f:
        return list(csv.DictReader(f))


def test_the_search_writes_its_tables_and_figure_with_the_paper_first(
        client: Any, tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    result = run_search(spec, client)
    paths = write_report(result, tmp_path)
    assert {p.name for p in paths} == {'trials.csv', 'pareto.csv', 'runs.csv', 'pareto.png',
                                       'summary.json'}
    assert (tmp_path / 'pareto.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    trials = read(tmp_path / 'trials.csv')
    assert [int(r['number']) for r in trials] == [0, 1, 2, 3]
    paper = trials[0]
    assert paper['source'] == 'paper'
    assert (float(paper['k_y']), float(paper['k_delta']), float(paper['k_mu']),
            int(paper['horizon'])) == (0.06, 5e-7, 1e-5, 13)
    assert paper['feasible'] == 'True' and paper['state'] == 'COMPLETE'
    assert {r['source'] for r in trials[1:]} == {'tpe'}  # the default sampler
    runs = read(tmp_path / 'runs.csv')
    assert len(runs) == 4 * 2 and {r['scenario'] for r in runs} == {'near', 'away'}
    # the objectives of a trial are the reductions of its runs
    mine = [r for r in runs if r['number'] == '0']
    assert float(paper['settle_mean_s']) == pytest.approx(
        sum(float(r['settle_s']) for r in mine) / 2)
    assert float(paper['overshoot_max_m']) == max(float(r['overshoot_m']) for r in mine)
    # the front: feasible, non-dominated in the three objectives
    front = read(tmp_path / 'pareto.csv')
    assert front and all(r['feasible'] == 'True' and r['pareto'] == 'True' for r in front)
    objectives = ('settle_mean_s', 'overshoot_max_m', 'effort_mean_m')
    feasible = [r for r in trials if r['feasible'] == 'True']
    for r in front:
        a = [float(r[k]) for k in objectives]
        for o in feasible:
            b = [float(o[k]) for k in objectives]
            assert not (all(x <= y for x, y in zip(b, a)) and b != a), (r, o)


# past the samplers' random start: TPE models from trial 2 on (startup_trials 2), NSGA-II
# breeds its second generation (population 2) from trial 2 on
@pytest.mark.parametrize('sampler', ['tpe', 'nsga2'])
def test_the_same_seed_gives_the_same_trials(client: Any, tmp_path: Path, sampler: str) -> None:
    spec = parse_spec(SPEC | {'duration': 45.0, 'scenarios': SPEC['scenarios'][:1],
                              'study': SPEC['study'] | {'trials': 4, 'sampler': sampler,
                                                        'startup_trials': 2}})
    tables = []
    for name in ('a', 'b'):
        write_report(run_search(spec, client), tmp_path / name)
        tables.append((read(tmp_path / name / 'trials.csv'),
                       [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                        for r in read(tmp_path / name / 'runs.csv')]))
    assert tables[0] == tables[1]
    other = run_search(spec.with_study(seed=12), client)
    assert [t.weights for t in other.trials][0] == Weights.paper()
    assert [t.weights for t in other.trials][1:] != [
        Weights(float(r['k_y']), float(r['k_delta']), float(r['k_mu']), int(r['horizon']))
        for r in tables[0][0][1:]]


def test_a_trial_whose_runs_do_not_settle_is_infeasible(client: Any, tmp_path: Path) -> None:
    # 30 s: y(0) = 1 m does not settle into 0.05 m (the paper's weights need 42.5 s)
    spec = parse_spec(SPEC | {'duration': 30.0, 'scenarios': SPEC['scenarios'][:1],
                              'study': SPEC['study'] | {'trials': 2}})
    result = run_search(spec, client)
    write_report(result, tmp_path)
    paper = read(tmp_path / 'trials.csv')[0]
    assert paper['source'] == 'paper' and paper['state'] == 'COMPLETE'
    assert paper['feasible'] == 'False' and paper['not_converged'] == '1'
    assert paper['reason'] == 'near: not settled'
    assert float(paper['settle_mean_s']) == 30.0  # a run that does not settle counts its duration
    assert result.study.trials[0].constraints == {'not_converged': 1.0, 'violations': 0.0}
    assert result.pick is None or result.pick.number != 0


def test_the_command_on_an_existing_scheduler(client: Any, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC | {'scenarios': SPEC['scenarios'][:1]}))
    out = tmp_path / 'out'
    address = client.scheduler.address
    assert address.startswith('tcp://127.0.0.1:')
    assert main([str(spec), '--out', str(out), '--trials', '2', '--scheduler', address,
                 '--quiet']) == 0
    printed = capsys.readouterr().out
    assert 'paper  0' in printed and 'wrote' in printed
    assert len(read(out / 'trials.csv')) == 2 and (out / 'pareto.png').is_file()


def test_an_interrupted_search_keeps_the_trials_told(client: Any, tmp_path: Path) -> None:
    spec = parse_spec(SPEC | {'scenarios': SPEC['scenarios'][:1]})

    def stop(rec: Any, budget: int) -> None:
        if rec.number == 1:
            raise KeyboardInterrupt  # what Ctrl-C raises in the command

    result = run_search(spec, client, on_trial=stop)
    assert result.interrupted and [t.number for t in result.trials] == [0, 1]
    assert result.paper.number == 0
    write_report(result, tmp_path)
    assert len(read(tmp_path / 'trials.csv')) == 2


def test_sigterm_stops_the_command_and_writes_the_trials_told(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    import yaml

    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC | {'scenarios': SPEC['scenarios'][:1],
                                           'study': SPEC['study'] | {'trials': 500}}))
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, '-m', 'los_mpc_guidance.tools.tune', str(spec),
                             '--out', str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 240.0
        for line in proc.stdout:  # the first trial told: the cluster runs
            if 'trial 2/500' in line or time.monotonic() > deadline:
                break
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert 'interrupted after' in err
    rows = read(out / 'trials.csv')
    assert 2 <= len(rows) < 500 and rows[0]['source'] == 'paper'

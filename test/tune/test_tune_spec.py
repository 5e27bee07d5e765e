"""Tuning specs: the shipped spec loads; a bad spec or option fails before anything runs, with
the key's path and the rule in the message."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from los_mpc_guidance.errors import ParameterError, TuneSpecError
from los_mpc_guidance.tools.tune import main
from los_mpc_guidance.tuning.evaluate import Evaluation, run_one
from los_mpc_guidance.tuning.spec import Weights, load_spec, parse_spec

REPO = Path(__file__).resolve().parents[2]
DEFAULT = REPO / 'config' / 'tuning' / 'default.yaml'

SMALL: dict[str, Any] = {
    'duration': 50.0,
    'scenarios': [{'name': 'near', 'y0': 1.0}],
    'study': {'trials': 3, 'seed': 7, 'population': 2},
}


def with_(path: str, value: Any) -> dict[str, Any]:
    """SMALL with the key at ``path`` (dots; list indices as numbers) set to ``value``."""
    raw = copy.deepcopy(SMALL)
    node: Any = raw
    keys = [int(k) if k.isdigit() else k for k in path.split('.')]
    for k in keys[:-1]:
        if isinstance(k, str) and k not in node:
            node[k] = {}
        node = node[k]
    node[keys[-1]] = value
    return raw


def test_the_shipped_spec_loads_with_the_paper_inside_every_range() -> None:
    spec = load_spec(DEFAULT)
    assert [s.name for s in spec.scenarios] == ['paper', 'towards', 'port_away', 'near_away',
                                               'far']
    assert spec.scenarios[0].y0 == 4.0 and spec.scenarios[0].delta0 == 6.0  # Section 5
    paper = Weights.paper().as_dict()
    assert paper == {'k_y': 0.06, 'k_delta': 5e-7, 'k_mu': 1e-5, 'horizon': 13}
    for k, r in spec.search.items():
        assert r.low <= paper[k] <= r.high
    assert spec.search['horizon'].integer and not spec.search['k_y'].integer
    assert spec.study.sampler == 'tpe' and spec.engine == 'compiled'


def test_yaml_exponents_without_a_dot_are_numbers() -> None:
    # PyYAML (YAML 1.1) reads 5e-9 as a string
    raw = yaml.safe_load('search: {k_delta: {low: 5e-9, high: 1e-4}}')
    spec = parse_spec(SMALL | raw)
    assert spec.search['k_delta'].low == 5e-9


@pytest.mark.parametrize('raw, match', [
    (SMALL | {'budget': 3}, r'^budget: unknown key'),
    (with_('scenarios.0.x0', 1.0), r'^scenarios\[0\]\.x0: unknown key'),
    (with_('scenarios.0.y0', float('nan')), r'^scenarios\[0\]\.y0: nan must be finite'),
    (with_('scenarios.0.delta0', 2.0),
     r'^scenarios\[0\]\.delta0: 2\.0 must lie in \[Delta1, Delta2\]'),
    (SMALL | {'scenarios': [{'name': 'a', 'y0': 1.0}, {'name': 'a', 'y0': 2.0}]},
     r"scenarios\[1\]\.name: 'a' is used twice"),
    (SMALL | {'scenarios': []}, r'^scenarios: must be a non-empty list'),
    (with_('search.k_y', {'low': 0.5, 'high': 0.1}), r'^search\.k_y: low = 0\.5 must be below'),
    (with_('search.k_y', {'low': 0.1, 'high': 1.0}),
     r"^search\.k_y: \[0\.1, 1\.0\] must contain the paper's value 0\.06"),
    (with_('search.k_mu', {'low': -1.0, 'high': 1.0}), r'^search\.k_mu\.low: -1\.0 must be > 0'),
    (with_('search.horizon', {'low': 6.5, 'high': 20}),
     r'^search\.horizon\.low: 6\.5 must be an integer'),
    (with_('search.horizon', {'low': 6}), r'^search\.horizon\.high: missing'),
    (with_('search.k_y', {'low': 0.01, 'high': float('inf')}),
     r'^search\.k_y\.high: inf must be finite'),
    (with_('study.sampler', 'grid'), r"^study\.sampler: 'grid' must be one of"),
    (with_('study.trials', 0), r'^study\.trials: 0 must be >= 1'),
    (with_('study.startup_trials', 0), r'^study\.startup_trials: 0 must be >= 1'),
    (with_('study.startup_trials', 2.5), r'^study\.startup_trials: 2\.5 must be an integer'),
    (with_('objective.overshoot_max_m', float('nan')), r'^objective\.overshoot_max_m: nan'),
    (SMALL | {'engine': 'fast'}, r"^engine: 'fast' must be one of"),
    (SMALL | {'duration': -1.0}, r'^duration: -1\.0 must be > 0'),
])
def test_a_bad_spec_names_the_key_and_the_rule(raw: dict[str, Any], match: str) -> None:
    with pytest.raises(TuneSpecError, match=match):
        parse_spec(raw)


def test_command_line_overrides_are_validated_like_the_file() -> None:
    spec = parse_spec(SMALL)
    assert spec.with_study(trials=5, seed=None).study.trials == 5
    assert spec.with_study(trials=5).study.seed == 7
    with pytest.raises(TuneSpecError, match=r'^study\.trials: -2 must be >= 1'):
        spec.with_study(trials=-2)


def test_a_tuning_spec_error_is_a_parameter_error() -> None:
    assert issubclass(TuneSpecError, ParameterError)


@pytest.mark.parametrize('args, match', [
    (['--trials', '0'], 'study.trials: 0 must be >= 1'),
    (['--workers', '0'], '--workers: 0 must be >= 1'),
])
def test_the_command_refuses_bad_options_before_anything_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], match: str) -> None:
    out = tmp_path / 'out'
    assert main([str(DEFAULT), '--out', str(out), *args]) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_the_command_refuses_a_bad_spec_file_and_a_used_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('scenarios: [{name: a, y0: .nan}]\n')
    assert main([str(bad), '--out', str(tmp_path / 'o')]) == 2
    assert 'scenarios[0].y0: nan must be finite' in capsys.readouterr().err
    used = tmp_path / 'used'
    used.mkdir()
    (used / 'trials.csv').write_text('')
    assert main([str(DEFAULT), '--out', str(used)]) == 2
    assert 'is not an empty folder' in capsys.readouterr().err
    assert main([str(DEFAULT), '--out', str(tmp_path / 'c'), '--check']) == 0
    assert not (tmp_path / 'c').exists()


def test_a_run_that_raises_is_an_error_and_fails_its_trial() -> None:
    spec = parse_spec(SMALL)
    bad = Weights(-1.0, 5e-7, 1e-5, 13)  # MpcParams refuses K_y <= 0 inside the run
    out = run_one(spec.scenarios[0], spec, bad)
    assert out.error.startswith('ParameterError: mpc.k_y = -1.0 must be')
    ev = Evaluation.of(bad, [out], spec.duration)
    assert ev.failed and not ev.feasible and 'near: ParameterError' in ev.reason()


def test_startup_trials_reach_the_tpe_sampler() -> None:
    """The random start of TPE is the spec's (the search's determinism test relies on trials past
    it being modelled within its 4-trial budget)."""
    from los_mpc_guidance.tuning.search import make_sampler
    assert parse_spec(SMALL).study.startup_trials == 10  # Optuna's default
    spec = parse_spec(SMALL).with_study(startup_trials=2)
    assert make_sampler(spec)._n_startup_trials == 2

"""Tuning specs: parse and validate (before anything runs) what ``los_mpc_tune`` searches.

A spec is a YAML mapping (``config/tuning/default.yaml``)::

    duration: 120.0          # s, simulated time of every run
    engine: compiled         # compiled | reference (simulate(cfg, engine=...))
    native: false            # compiled engine: the MPC's functions as C (one compile per weight
                             # set) or in CasADi's virtual machine (the default: no compile)
    scenarios:               # the initial conditions every parameter set is run from
      - {name: paper, y0: 4.0}                  # the paper's start (Section 5)
      - {name: towards, y0: 4.0, psi_rel0: -0.5}
    search:                  # the MPC's weights of (23), log-uniform; H_p, integer
      k_y: {low: 0.006, high: 0.6}
      k_delta: {low: 5.0e-9, high: 5.0e-5}
      k_mu: {low: 1.0e-7, high: 1.0e-3}
      horizon: {low: 6, high: 20}
    objective:
      overshoot_max_m: 0.05  # the pick: the lowest mean settle time with overshoot <= this
    study:
      sampler: tpe           # tpe | nsga2 (Optuna, multi-objective, constrained)
      trials: 80             # budget, the paper's trial included
      seed: 2009             # the sampler's seed: the same spec gives the same trials
      population: 16         # NSGA-II's population (sampler: nsga2)
      startup_trials: 10     # TPE's random trials before it models (sampler: tpe; Optuna's default)
      in_flight: 2           # trials evaluated at once on the cluster

Scenario keys (:data:`SCENARIO_KEYS`): ``name``; the initial state in the path frame ``y0`` (m,
cross-track), ``psi_rel0`` (rad, psi - chi_p), ``u0`` (m/s, default u_d), ``v0`` (m/s), ``r0``
(rad/s); ``delta0`` (m, Delta(0), default 6 m as in the paper). Everything else is the paper's
experiment (:func:`los_mpc_guidance.tools.paper_experiment.paper_configs`: 200-Hz control,
Theorem 1's constants, the MPC's T_s = 1 s and discretisation); only K_y, K_Delta, K_mu and
H_p change from trial to trial.

Every search range must contain the paper's value (K_y = 0.06, K_Delta = 5e-7, K_mu = 1e-5,
H_p = 13: the first trial, the reference of the result). Every error is a
:class:`~los_mpc_guidance.errors.TuneSpecError` whose message starts with the key's path.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..core.mpc import MpcParams
from ..core.simulation import ENGINES, SimConfig
from ..core.stability import StabilityParams
from ..errors import ParameterError, TuneSpecError

TOP_KEYS = ('duration', 'engine', 'native', 'scenarios', 'search', 'objective', 'study')
SCENARIO_KEYS = ('name', 'y0', 'psi_rel0', 'u0', 'v0', 'r0', 'delta0')
WEIGHTS = ('k_y', 'k_delta', 'k_mu')
SEARCH_KEYS = (*WEIGHTS, 'horizon')
OBJECTIVE_KEYS = ('overshoot_max_m',)
STUDY_KEYS = ('sampler', 'trials', 'seed', 'population', 'in_flight', 'startup_trials')
SAMPLERS = ('nsga2', 'tpe')

_NUMBER = re.compile(r'^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$')


@dataclass(frozen=True)
class Weights:
    """One point of the search: the weights of (23) (K_y 1/s, K_Delta 1/s^2, K_mu) and H_p."""

    k_y: float
    k_delta: float
    k_mu: float
    horizon: int

    @staticmethod
    def paper() -> 'Weights':
        """The paper's (Section 5): K_y = 0.06, K_Delta = 5e-7, K_mu = 1e-5, H_p = 13."""
        m = MpcParams()
        return Weights(m.k_y, m.k_delta, m.k_mu, m.horizon)

    def mpc_params(self) -> MpcParams:
        """The paper experiment's MPC settings with these weights and horizon."""
        return dataclasses.replace(MpcParams(), k_y=self.k_y, k_delta=self.k_delta,
                                   k_mu=self.k_mu, horizon=self.horizon)

    def as_dict(self) -> dict[str, float | int]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Range:
    """A search range, both ends included; log-uniform for the weights, integer for H_p."""

    low: float
    high: float
    log: bool = True
    integer: bool = False


@dataclass(frozen=True)
class TuneScenario:
    """One initial condition, in the path frame (see :data:`SCENARIO_KEYS`)."""

    name: str
    y0: float
    psi_rel0: float = 0.0
    u0: float | None = None
    v0: float = 0.0
    r0: float = 0.0
    delta0: float = 6.0


@dataclass(frozen=True)
class StudySettings:
    sampler: str = 'tpe'
    trials: int = 80
    seed: int = 2009
    population: int = 16
    in_flight: int = 2
    #: TPE's trials sampled at random before it models the results (Optuna's n_startup_trials)
    startup_trials: int = 10


@dataclass(frozen=True)
class TuneSpec:
    """A validated tuning spec (build it with :func:`parse_spec` or :func:`load_spec`)."""

    scenarios: tuple[TuneScenario, ...]
    search: dict[str, Range]
    duration: float = 120.0
    engine: str = 'compiled'
    native: bool = False
    overshoot_max_m: float = 0.05
    study: StudySettings = StudySettings()

    def config(self, scenario: TuneScenario, weights: Weights) -> SimConfig:
        """The run of ``scenario`` with ``weights``: the paper's MPC experiment otherwise."""
        return SimConfig(duration=self.duration, delta_mode='mpc', delta0=scenario.delta0,
                         y0=scenario.y0, psi_rel0=scenario.psi_rel0, u0=scenario.u0,
                         v0=scenario.v0, r0=scenario.r0, mpc=weights.mpc_params())

    def with_study(self, **changes: Any) -> 'TuneSpec':
        """The spec with study settings replaced (the command line's ``--trials``, ``--seed``),
        validated as the file's are."""
        raw = dataclasses.asdict(self.study)
        raw.update({k: v for k, v in changes.items() if v is not None})
        return dataclasses.replace(self, study=_study(raw, 'study'))


def load_spec(path: Path | str) -> TuneSpec:
    """Read and validate a spec file."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise TuneSpecError(f'{p}: cannot read the spec: {err}') from err
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise TuneSpecError(f'{p}: not YAML: {err}') from err
    return parse_spec(raw)


def parse_spec(raw: Any) -> TuneSpec:
    """Validate a spec given as a mapping; every rule is checked before anything runs."""
    top = _mapping(raw, '(spec)', TOP_KEYS, required=('scenarios',))
    duration = _number(top.get('duration', 120.0), 'duration', positive=True)
    engine = top.get('engine', 'compiled')
    if engine not in ENGINES:
        raise TuneSpecError(f'engine: {engine!r} must be one of {list(ENGINES)}')
    native = top.get('native', False)
    if not isinstance(native, bool):
        raise TuneSpecError(f'native: {native!r} must be true or false')
    scenarios = _scenarios(top['scenarios'], duration)
    search = _search(top.get('search', {}))
    obj = _mapping(top.get('objective', {}), 'objective', OBJECTIVE_KEYS)
    bound = _number(obj.get('overshoot_max_m', 0.05), 'objective.overshoot_max_m', positive=True)
    study = _study(top.get('study', {}), 'study')
    return TuneSpec(scenarios=scenarios, search=search, duration=duration, engine=engine,
                    native=native, overshoot_max_m=bound, study=study)


DEFAULT_SEARCH = {
    'k_y': Range(0.006, 0.6),
    'k_delta': Range(5e-9, 5e-5),
    'k_mu': Range(1e-7, 1e-3),
    'horizon': Range(6, 20, log=False, integer=True),
}


def _mapping(raw: Any, where: str, keys: tuple[str, ...],
             required: tuple[str, ...] = ()) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise TuneSpecError(f'{where}: must be a mapping, got {type(raw).__name__}')
    for k in raw:
        if k not in keys:
            prefix = '' if where == '(spec)' else f'{where}.'
            raise TuneSpecError(f'{prefix}{k}: unknown key (allowed: {", ".join(keys)})')
    for k in required:
        if k not in raw:
            raise TuneSpecError(f'{k}: missing (required)')
    return raw


def _number(v: Any, where: str, positive: bool = False) -> float:
    if isinstance(v, str) and _NUMBER.match(v.strip()):
        v = float(v)  # YAML 1.1 reads 5e-7 (no dot) as a string
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TuneSpecError(f'{where}: {v!r} must be a number')
    x = float(v)
    if not math.isfinite(x):
        raise TuneSpecError(f'{where}: {v!r} must be finite')
    if positive and x <= 0.0:
        raise TuneSpecError(f'{where}: {v!r} must be > 0')
    return x


def _integer(v: Any, where: str, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise TuneSpecError(f'{where}: {v!r} must be an integer')
    if v < minimum:
        raise TuneSpecError(f'{where}: {v} must be >= {minimum}')
    return v


def _scenarios(raw: Any, duration: float) -> tuple[TuneScenario, ...]:
    if not isinstance(raw, list) or not raw:
        raise TuneSpecError('scenarios: must be a non-empty list of mappings')
    out: list[TuneScenario] = []
    names: set[str] = set()
    st = StabilityParams()
    for i, item in enumerate(raw):
        where = f'scenarios[{i}]'
        m = _mapping(item, where, SCENARIO_KEYS, required=())
        for k in ('name', 'y0'):
            if k not in m:
                raise TuneSpecError(f'{where}.{k}: missing (required)')
        name = m['name']
        if not isinstance(name, str) or not re.fullmatch(r'[A-Za-z0-9_.-]+', name):
            raise TuneSpecError(f'{where}.name: {name!r} must be a word of letters, digits, '
                                '_ . - (it names the table columns)')
        if name in names:
            raise TuneSpecError(f'{where}.name: {name!r} is used twice')
        names.add(name)
        vals: dict[str, Any] = {'name': name}
        for k in ('y0', 'psi_rel0', 'v0', 'r0', 'delta0', 'u0'):
            if k in m and not (k == 'u0' and m[k] is None):
                vals[k] = _number(m[k], f'{where}.{k}', positive=k in ('delta0', 'u0'))
        sc = TuneScenario(**vals)
        if not st.delta1 <= sc.delta0 <= st.delta2:
            raise TuneSpecError(f'{where}.delta0: {sc.delta0} must lie in [Delta1, Delta2] = '
                                f'[{st.delta1}, {st.delta2}] (11)')
        try:  # the rest of SimConfig's rules, with the paper's weights
            TuneSpec((sc,), DEFAULT_SEARCH, duration).config(sc, Weights.paper())
        except ParameterError as err:
            raise TuneSpecError(f'{where}: {err}') from err
        out.append(sc)
    return tuple(out)


def _search(raw: Any) -> dict[str, Range]:
    m = _mapping(raw, 'search', SEARCH_KEYS)
    paper = Weights.paper().as_dict()
    out = dict(DEFAULT_SEARCH)
    for k, v in m.items():
        where = f'search.{k}'
        r = _mapping(v, where, ('low', 'high'), required=())
        for end in ('low', 'high'):
            if end not in r:
                raise TuneSpecError(f'{where}.{end}: missing (required)')
        if k == 'horizon':
            lo = _integer(r['low'], f'{where}.low', 1)
            hi = _integer(r['high'], f'{where}.high', 1)
            rng = Range(lo, hi, log=False, integer=True)
        else:
            lo = _number(r['low'], f'{where}.low', positive=True)
            hi = _number(r['high'], f'{where}.high', positive=True)
            rng = Range(lo, hi)
        if not lo < hi:
            raise TuneSpecError(f'{where}: low = {lo} must be below high = {hi}')
        out[k] = rng
    for k, rng in out.items():
        if not rng.low <= paper[k] <= rng.high:
            raise TuneSpecError(f'search.{k}: [{rng.low}, {rng.high}] must contain the paper\'s '
                                f'value {paper[k]} (its trial is the reference)')
    return out


def _study(raw: Any, where: str) -> StudySettings:
    m = _mapping(raw, where, STUDY_KEYS)
    d = StudySettings()
    sampler = m.get('sampler', d.sampler)
    if sampler not in SAMPLERS:
        raise TuneSpecError(f'{where}.sampler: {sampler!r} must be one of {list(SAMPLERS)}')
    trials = _integer(m.get('trials', d.trials), f'{where}.trials', 1)
    seed = _integer(m.get('seed', d.seed), f'{where}.seed', 0)
    population = _integer(m.get('population', d.population), f'{where}.population', 2)
    in_flight = _integer(m.get('in_flight', d.in_flight), f'{where}.in_flight', 1)
    startup = _integer(m.get('startup_trials', d.startup_trials), f'{where}.startup_trials', 1)
    return StudySettings(sampler, trials, seed, population, in_flight, startup)

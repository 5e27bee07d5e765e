"""Campaign specs: parse, validate (before anything runs) and expand into scenarios.

A spec is a YAML mapping (see ``config/campaigns/*.yaml``)::

    name: monte_carlo            # a label
    seed: 2009                   # numpy.random.default_rng(seed) draws the random samples
    engine: compiled             # compiled (default) | reference (simulate(cfg, engine=...))
    vessel: otter                # optional: a vessel file (name or path, core/vessels.py)
    base:                        # settings shared by every scenario, one block per dataclass
      sim: {duration: 400.0, dt: 0.005}     # SimConfig's scalar fields
      vessel: {}                 # VesselParams: the autopilot's and the MPC's model
      guidance: {}               # GuidanceParams (u_d, gains of (4)-(5))
      stability: {}              # StabilityParams (Delta1, Delta2, Delta_bar, alpha of Theorem 1)
      mpc: {}                    # MpcParams (T_s, H_p, weights of (23), ...)
      path: {}                   # StraightPath
    fixed: {current_speed: 0.05} # factors with one value for every scenario
    grid:                        # factors crossed with each other (cartesian product)
      delta_mode: [mpc, constant]
    random:                      # n samples, each crossed with every grid point
      n: 10000
      factors:
        y0: {uniform: [-50.0, 50.0]}
        mpc.horizon: {integers: [8, 16]}
    traces: {count: 200, every_s: 1.0}   # keep (t, y, psi, Delta) of the first scenarios

Factors (:data:`FACTORS`, plus ``mpc.<field>`` for any :class:`MpcParams` field and
``mismatch.<field>`` for any :class:`VesselParams` field, or ``mismatch.mass`` /
``mismatch.damping`` for all of M's / D's entries at once): the initial state in the path frame
(``y0`` m, ``psi0`` rad = psi - chi_p, ``u0`` ``v0`` m/s, ``r0`` rad/s, ``delta0`` m = Delta(0),
the constant value in constant mode), ``delta_mode`` (mpc | constant), the current
(``current_speed`` m/s, ``current_direction`` rad from the path's course, positive to
starboard: pi/2 flows across the path towards +y) and the plant-vs-model mismatch (a factor > 0
multiplying that entry of the *plant's* VesselParams; the autopilot and the MPC keep the
nominal model).

Distributions: ``uniform: [lo, hi]``, ``loguniform: [lo, hi]`` (lo > 0), ``integers: [lo, hi]``
(both inclusive), ``choice: [a, b, ...]``.

Expansion is deterministic: the random factors are drawn in the spec's order, each as one
vector of n values from the same generator; scenario ``index = sample * n_grid + grid_point``
(so the first N scenarios hold whole grid points of the first samples: paired MPC and
constant-Delta runs of the same initial condition) and ``id = f'{seed}-{index:06d}'``. A
scenario carries its own values, so it is the same on any worker.

``vessel`` (a name in ``config/vessels/`` or a path to a vessel ``.yaml``) fills
``base.vessel``, ``base.guidance`` (u_d, gains), ``base.stability`` and ``base.mpc`` (k_y) with
the file's values before the spec's own base blocks, which win where they set a field; a file
that breaks a rule (Theorem 1's bound from its model, ...) is refused naming the rule. Delta(0)
stays the ``delta0`` factor (default 6 m).

Every error is a :class:`~los_mpc_guidance.errors.SpecError` whose message starts with the
path of the offending key.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError, SpecError
from ..core.guidance import GuidanceParams, StraightPath
from ..core.model import VesselModel, VesselParams
from ..core.mpc import MpcParams
from ..core.plausibility import PlausibilityParams
from ..core.simulation import SimConfig
from ..core.stability import StabilityParams, StabilitySet

ENGINES = ('reference', 'compiled')

TOP_KEYS = ('name', 'description', 'seed', 'engine', 'vessel', 'base', 'fixed', 'grid', 'random',
            'traces')
RANDOM_KEYS = ('n', 'factors')
TRACE_KEYS = ('count', 'every_s')
DISTRIBUTIONS = ('uniform', 'loguniform', 'integers', 'choice')

#: SimConfig's fields a spec may set in base.sim (the others are factors, or not for campaigns:
#: ``mpc_budget_s`` would make a run depend on the machine's speed)
SIM_FIELDS = ('duration', 'dt', 'plant_integrator', 'clamp_per_step', 'control_rate',
              'wire_frames', 'mu_timeout', 'odom_timeout')

#: the dataclass behind each base block
SECTIONS: dict[str, type] = {
    'vessel': VesselParams, 'guidance': GuidanceParams, 'stability': StabilityParams,
    'mpc': MpcParams, 'path': StraightPath,
}

MASS = ('m11', 'm22', 'm23', 'm33')
DAMPING = ('d11', 'd22', 'd23', 'd32', 'd33')
VESSEL_FIELDS = tuple(f.name for f in dataclasses.fields(VesselParams))
MPC_FIELDS = tuple(f.name for f in dataclasses.fields(MpcParams))


def _finite(v: Any) -> str | None:
    return None if _is_number(v) and math.isfinite(v) else 'must be a finite number'


def _positive(v: Any) -> str | None:
    return _finite(v) or (None if v > 0.0 else 'must be > 0')


def _non_negative(v: Any) -> str | None:
    return _finite(v) or (None if v >= 0.0 else 'must be >= 0')


def _mode(v: Any) -> str | None:
    return None if v in ('mpc', 'constant') else "must be 'mpc' or 'constant'"


@dataclass(frozen=True)
class Factor:
    """One scenario parameter: its unit and the check each of its values must pass."""

    unit: str
    check: Callable[[Any], str | None]
    text: bool = False  # a string factor (only 'choice' and grid lists)


#: the named factors; ``mpc.<field>`` and ``mismatch.<field|mass|damping>`` are added by
#: :func:`factor`
FACTORS: dict[str, Factor] = {
    'y0': Factor('m', _finite),
    'psi0': Factor('rad', _finite),
    'u0': Factor('m/s', _finite),
    'v0': Factor('m/s', _finite),
    'r0': Factor('rad/s', _finite),
    'delta0': Factor('m', _positive),
    'delta_mode': Factor('', _mode, text=True),
    'current_speed': Factor('m/s', _non_negative),
    'current_direction': Factor('rad', _finite),
}


def factor(name: str) -> Factor | None:
    """The :class:`Factor` called ``name``, or None if there is none."""
    if name in FACTORS:
        return FACTORS[name]
    section, _, field = name.partition('.')
    if section == 'mpc' and field in MPC_FIELDS:
        default = getattr(MpcParams(), field)
        return Factor('', lambda v: None if _is_number(v) or isinstance(v, str) else
                      'must be a number or a string', text=isinstance(default, str))
    if section == 'mismatch' and (field in VESSEL_FIELDS or field in ('mass', 'damping')):
        return Factor('factor', _positive)
    return None


def factor_names() -> list[str]:
    return (list(FACTORS) + [f'mpc.{f}' for f in MPC_FIELDS]
            + [f'mismatch.{f}' for f in ('mass', 'damping', *VESSEL_FIELDS)])


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _unknown(path: str, key: Any, allowed: Iterable[str]) -> SpecError:
    allowed = list(allowed)
    close = difflib.get_close_matches(str(key), allowed, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ''
    return SpecError(f'{path}: unknown key {key!r}{hint}; known: {", ".join(allowed)}')


def _mapping(doc: Any, path: str) -> Mapping[str, Any]:
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise SpecError(f'{path}: must be a mapping, got {type(doc).__name__}')
    for k in doc:
        if not isinstance(k, str):
            raise SpecError(f'{path}: keys must be strings, got {k!r}')
    return doc


def _join(path: str, key: str) -> str:
    return f'{path}.{key}' if path else key


@dataclass(frozen=True)
class Distribution:
    """A random factor's law; :meth:`draw` gives n values from ``rng``."""

    kind: str
    args: tuple[Any, ...]

    def draw(self, rng: np.random.Generator, n: int) -> list[Any]:
        if self.kind == 'uniform':
            return [float(x) for x in rng.uniform(self.args[0], self.args[1], n)]
        if self.kind == 'loguniform':
            lo, hi = math.log(self.args[0]), math.log(self.args[1])
            return [float(math.exp(x)) for x in rng.uniform(lo, hi, n)]
        if self.kind == 'integers':
            return [int(x) for x in rng.integers(self.args[0], self.args[1], n, endpoint=True)]
        idx = rng.integers(0, len(self.args), n)
        return [self.args[int(i)] for i in idx]

    def support(self) -> tuple[Any, ...]:
        """The values the factor's check is applied to (the ends, or every choice)."""
        return self.args


def _check_value(name: str, fac: Factor, v: Any, path: str) -> Any:
    if isinstance(v, float) and math.isnan(v):
        raise SpecError(f'{path}: {name} = nan: NaN is not a value')
    if not fac.text and not _is_number(v):
        raise SpecError(f'{path}: {name} = {v!r} must be a number')
    if fac.text and not isinstance(v, (str, int, float)):
        raise SpecError(f'{path}: {name} = {v!r} must be a value')
    why = fac.check(v)
    if why is not None:
        unit = f' {fac.unit}' if fac.unit and fac.unit != 'factor' else ''
        raise SpecError(f'{path}: {name} = {v!r}{unit} {why}')
    return float(v) if isinstance(v, float) else v


def _parse_distribution(name: str, fac: Factor, doc: Any, path: str) -> Distribution:
    d = _mapping(doc, path)
    if len(d) != 1:
        raise SpecError(f'{path}: a distribution is one of {list(DISTRIBUTIONS)} with its '
                        f'arguments, e.g. {{uniform: [-50.0, 50.0]}}; got {dict(d)!r}')
    kind, args = next(iter(d.items()))
    if kind not in DISTRIBUTIONS:
        raise _unknown(path, kind, DISTRIBUTIONS)
    p = _join(path, kind)
    if not isinstance(args, list) or not args:
        raise SpecError(f'{p}: must be a non-empty list')
    vals = tuple(_check_value(name, fac, a, f'{p}[{i}]') for i, a in enumerate(args))
    if kind == 'choice':
        return Distribution(kind, vals)
    if len(vals) != 2:
        raise SpecError(f'{p}: must be [lo, hi], got {list(vals)}')
    lo, hi = vals
    if fac.text or not (_is_number(lo) and _is_number(hi)):
        raise SpecError(f'{p}: {kind} needs numbers, got {list(vals)}')
    if kind == 'integers':
        if not (isinstance(lo, int) and isinstance(hi, int)):
            raise SpecError(f'{p}: integers needs whole numbers, got {list(vals)}')
        if hi < lo:
            raise SpecError(f'{p}: the range [{lo}, {hi}] is empty (hi < lo)')
        return Distribution(kind, (lo, hi))
    if not hi > lo:
        raise SpecError(f'{p}: the range [{lo}, {hi}] must have lo < hi')
    if kind == 'loguniform' and not lo > 0.0:
        raise SpecError(f'{p}[0]: loguniform needs lo > 0, got {lo}')
    return Distribution(kind, (float(lo), float(hi)))


def _base_value(path: str, default: Any, v: Any, nullable: bool = False) -> Any:
    if v is None and nullable:
        return None
    if isinstance(v, float) and math.isnan(v):
        raise SpecError(f'{path} = nan: NaN is not a value')
    if isinstance(default, bool):
        if not isinstance(v, bool):
            raise SpecError(f'{path} = {v!r} must be true or false')
        return v
    if isinstance(default, int) and not isinstance(default, bool):
        if not (isinstance(v, int) and not isinstance(v, bool)):
            raise SpecError(f'{path} = {v!r} must be a whole number')
        return v
    if isinstance(default, float) or (default is None and nullable):
        if not _is_number(v):
            raise SpecError(f'{path} = {v!r} must be a number')
        if not math.isfinite(v):
            raise SpecError(f'{path} = {v!r} must be finite')
        return float(v)
    if isinstance(default, str):
        if not isinstance(v, str):
            raise SpecError(f'{path} = {v!r} must be a string')
        return v
    raise SpecError(f'{path}: cannot be set from a spec')


def _located(err: Exception, paths: Mapping[str, str], fallback: str) -> SpecError:
    """A SpecError for a dataclass's ParameterError, prefixed with the spec path of the field
    its message names (``mpc.horizon = ...`` -> ``base.mpc.horizon``): the first field of
    ``paths`` the message mentions, else ``fallback``."""
    msg = str(err)
    best, at = fallback, len(msg) + 1
    for key, path in paths.items():
        m = re.search(rf'(?<![\w.]){re.escape(key)}(?![\w])', msg)
        if m is not None and m.start() < at:
            best, at = path, m.start()
    return SpecError(f'{best}: {msg}')


@dataclass(frozen=True)
class Scenario:
    """One run: its id, index in the expanded spec and the value of every factor."""

    id: str
    index: int
    params: tuple[tuple[str, Any], ...]

    def as_dict(self) -> dict[str, Any]:
        return dict(self.params)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated spec (see the module docstring). ``document`` is the parsed mapping, as
    hashed by :meth:`digest`."""

    name: str
    seed: int
    engine: str
    base: Mapping[str, Mapping[str, Any]]
    fixed: Mapping[str, Any]
    grid: Mapping[str, tuple[Any, ...]]
    n_random: int
    random: Mapping[str, Distribution]
    trace_count: int
    trace_every_s: float
    document: Mapping[str, Any]
    #: spec path of each factor (``grid.delta_mode``, ``random.factors.y0``, ...)
    factor_paths: Mapping[str, str]

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(self.factor_paths)

    @property
    def n_grid(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1

    @property
    def n_scenarios(self) -> int:
        return self.n_grid * (self.n_random if self.random else 1)

    def digest(self) -> str:
        """sha256 of the canonical JSON of the document (comments and layout do not count)."""
        text = json.dumps(self.document, sort_keys=True, separators=(',', ':'))
        return hashlib.sha256(text.encode()).hexdigest()

    def with_engine(self, engine: str) -> 'CampaignSpec':
        if engine not in ENGINES:
            raise SpecError(f'engine = {engine!r} must be one of {list(ENGINES)}')
        doc = dict(self.document)
        doc['engine'] = engine
        return dataclasses.replace(self, engine=engine, document=doc)

    # --- expansion ---------------------------------------------------------------------------
    def scenarios(self, limit: int | None = None) -> list[Scenario]:
        """The expanded scenarios (the first ``limit`` of them, if given), in index order."""
        rng = np.random.default_rng(self.seed)
        n = self.n_random if self.random else 1
        draws = {name: d.draw(rng, n) for name, d in self.random.items()}
        grid_points = list(itertools.product(*self.grid.values())) if self.grid else [()]
        total = len(grid_points) * n
        count = total if limit is None else min(limit, total)
        out = []
        for index in range(count):
            s, g = divmod(index, len(grid_points))
            values: dict[str, Any] = dict(self.fixed)
            values.update(zip(self.grid, grid_points[g]))
            values.update({name: draws[name][s] for name in self.random})
            params = tuple((k, values[k]) for k in self.factor_names)
            out.append(Scenario(f'{self.seed}-{index:06d}', index, params))
        return out

    # --- one scenario's SimConfig ------------------------------------------------------------
    def config(self, scenario: Scenario) -> SimConfig:
        """The :class:`SimConfig` of ``scenario``, built from the dataclasses so their own
        validation applies.

        Raises:
            ParameterError: a dataclass refused a value (the message names the field).
        """
        p = scenario.as_dict()
        b = self.base
        vessel = VesselParams(**b.get('vessel', {}))
        mpc_changes = {k[4:]: v for k, v in p.items() if k.startswith('mpc.')}
        mpc = MpcParams(**{**b.get('mpc', {}), **mpc_changes})
        plant = _plant_vessel(vessel, {k[9:]: v for k, v in p.items()
                                       if k.startswith('mismatch.')})
        path = StraightPath(**b.get('path', {}))
        speed = float(p.get('current_speed', 0.0))
        current = None
        if speed > 0.0:
            a = path.course + float(p.get('current_direction', 0.0))
            current = (speed * math.cos(a), speed * math.sin(a))
        sim: dict[str, Any] = dict(b.get('sim', {}))
        for key, fld in (('y0', 'y0'), ('psi0', 'psi_rel0'), ('u0', 'u0'), ('v0', 'v0'),
                         ('r0', 'r0'), ('delta0', 'delta0'), ('delta_mode', 'delta_mode')):
            if key in p:
                sim[fld] = float(p[key]) if key != 'delta_mode' else p[key]
        return SimConfig(vessel=vessel, plant_vessel=plant, current_ned=current,
                         guidance=GuidanceParams(**b.get('guidance', {})),
                         stability=StabilityParams(**b.get('stability', {})), mpc=mpc, path=path,
                         **sim)


def _plant_vessel(vessel: VesselParams, factors: Mapping[str, float]) -> VesselParams | None:
    """The plant's VesselParams: ``vessel`` with the mismatch factors applied (None if none)."""
    if not factors:
        return None
    changes: dict[str, float] = {}
    for name, f in factors.items():
        fields = MASS if name == 'mass' else DAMPING if name == 'damping' else (name,)
        for fld in fields:
            changes[fld] = changes.get(fld, getattr(vessel, fld)) * float(f)
    if all(float(f) == 1.0 for f in factors.values()):
        return None
    return vessel.replace(**changes)


# --- parsing -----------------------------------------------------------------------------------
def load_spec(path: str | Path, validate_scenarios: bool = True) -> CampaignSpec:
    """Read and validate a spec file (see :func:`parse_spec`).

    Raises:
        SpecError: the file is not a valid spec (the message names the key).
        OSError: the file cannot be read.
    """
    import yaml

    text = Path(path).read_text()
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise SpecError(f'{path}: not valid YAML: {err}') from err
    return parse_spec(doc, validate_scenarios)


def _vessel_base(vessel: Any, base_doc: Mapping[str, Any]) -> Mapping[str, Any]:
    """``base_doc`` with the blocks of the vessel file ``vessel`` under it (None: as is)."""
    if vessel is None:
        return base_doc
    if not isinstance(vessel, str) or not vessel:
        raise SpecError(f'vessel = {vessel!r} must be a vessel name or the path of a vessel '
                        '.yaml file')
    from ..core.vessels import load_vessel
    try:
        v = load_vessel(vessel)
    except ParameterError as err:
        raise SpecError(f'vessel: {err}') from err
    guidance = {k: getattr(v.guidance, k) for k in ('u_d', 'k_u', 'k_psi', 'k_r', 'ilos_gain')}
    blocks = {'vessel': dataclasses.asdict(v.params), 'guidance': guidance,
              'stability': dataclasses.asdict(v.stability), 'mpc': dict(v.mpc_changes)}
    out = dict(base_doc)
    for sec, values in blocks.items():
        own = base_doc.get(sec)
        out[sec] = {**values, **(own if isinstance(own, Mapping) else {})}
    return out


def parse_spec(doc: Any, validate_scenarios: bool = True) -> CampaignSpec:
    """Validate a spec document (a mapping as YAML gives it) and return the spec.

    Every scenario's configuration is built and checked as well (``validate_scenarios``): the
    dataclasses' rules, Theorem 1 on the model (Delta1 > 2 X_d / Y_d, ...), Delta(0) in
    [Delta1, Delta2] for the MPC, an initial state the autopilot's plausibility gate accepts.

    Raises:
        SpecError: with the path of the offending key.
    """
    top = _mapping(doc, '<spec>')
    for k in top:
        if k not in TOP_KEYS:
            raise _unknown('<spec>', k, TOP_KEYS)
    name = top.get('name', 'campaign')
    if not isinstance(name, str) or not name:
        raise SpecError(f'name = {name!r} must be a non-empty string')
    seed = top.get('seed', 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise SpecError(f'seed = {seed!r} must be a whole number >= 0')
    engine = top.get('engine', 'compiled')
    if engine not in ENGINES:
        raise SpecError(f'engine = {engine!r} must be one of {list(ENGINES)}')

    # base blocks, each validated by building its dataclass
    base_doc = _vessel_base(top.get('vessel'), _mapping(top.get('base'), 'base'))
    base: dict[str, dict[str, Any]] = {}
    field_paths: dict[str, str] = {}
    for sec, block in base_doc.items():
        if sec != 'sim' and sec not in SECTIONS:
            raise _unknown('base', sec, ('sim', *SECTIONS))
        bpath = f'base.{sec}'
        block = _mapping(block, bpath)
        if sec == 'sim':
            defaults = SimConfig()
            allowed = SIM_FIELDS
        else:
            defaults = SECTIONS[sec]()
            allowed = tuple(f.name for f in dataclasses.fields(SECTIONS[sec]))
        vals: dict[str, Any] = {}
        for k, v in block.items():
            if k not in allowed:
                raise _unknown(bpath, k, allowed)
            vals[k] = _base_value(f'{bpath}.{k}', getattr(defaults, k), v,
                                  nullable=(sec == 'sim' and k == 'control_rate'))
            field_paths[f'{sec}.{k}'] = f'{bpath}.{k}'
        if sec != 'sim':
            try:
                SECTIONS[sec](**vals)
            except ParameterError as err:
                raise _located(err, field_paths, bpath) from err
        base[sec] = vals

    # factors
    factor_paths: dict[str, str] = {}

    def known(name: Any, path: str) -> Factor:
        fac = factor(name) if isinstance(name, str) else None
        if fac is None:
            raise _unknown(path, name, factor_names())
        if name in factor_paths:
            raise SpecError(f'{_join(path, name)}: factor {name!r} is given twice (also at '
                            f'{factor_paths[name]})')
        return fac

    fixed: dict[str, Any] = {}
    for k, v in _mapping(top.get('fixed'), 'fixed').items():
        fac = known(k, 'fixed')
        fixed[k] = _check_value(k, fac, v, f'fixed.{k}')
        factor_paths[k] = f'fixed.{k}'
    grid: dict[str, tuple[Any, ...]] = {}
    for k, v in _mapping(top.get('grid'), 'grid').items():
        fac = known(k, 'grid')
        if not isinstance(v, list) or not v:
            raise SpecError(f'grid.{k}: must be a non-empty list of values')
        grid[k] = tuple(_check_value(k, fac, x, f'grid.{k}[{i}]') for i, x in enumerate(v))
        factor_paths[k] = f'grid.{k}'
    rnd = _mapping(top.get('random'), 'random')
    for k in rnd:
        if k not in RANDOM_KEYS:
            raise _unknown('random', k, RANDOM_KEYS)
    random: dict[str, Distribution] = {}
    n_random = 0
    if rnd:
        n_random = rnd.get('n', None)
        if not (isinstance(n_random, int) and not isinstance(n_random, bool) and n_random >= 1):
            raise SpecError(f'random.n = {n_random!r} must be a whole number >= 1')
        for k, v in _mapping(rnd.get('factors'), 'random.factors').items():
            fac = known(k, 'random.factors')
            random[k] = _parse_distribution(k, fac, v, f'random.factors.{k}')
            factor_paths[k] = f'random.factors.{k}'
        if not random:
            raise SpecError('random.factors: give at least one factor (or drop random)')

    tr = _mapping(top.get('traces'), 'traces')
    for k in tr:
        if k not in TRACE_KEYS:
            raise _unknown('traces', k, TRACE_KEYS)
    count = tr.get('count', 0)
    if not (isinstance(count, int) and not isinstance(count, bool) and count >= 0):
        raise SpecError(f'traces.count = {count!r} must be a whole number >= 0')
    every = tr.get('every_s', 1.0)
    if not (_is_number(every) and math.isfinite(every) and every > 0.0):
        raise SpecError(f'traces.every_s = {every!r} must be a finite number > 0')

    document = {'name': name, 'seed': seed, 'engine': engine, 'base': base, 'fixed': fixed,
                'grid': {k: list(v) for k, v in grid.items()},
                'random': ({'n': n_random, 'factors': {k: {d.kind: list(d.args)}
                                                       for k, d in random.items()}}
                           if random else {}),
                'traces': {'count': count, 'every_s': float(every)}}
    spec = CampaignSpec(name=name, seed=seed, engine=engine, base=base, fixed=fixed, grid=grid,
                        n_random=n_random, random=random, trace_count=count,
                        trace_every_s=float(every), document=document,
                        factor_paths=factor_paths)
    if validate_scenarios:
        check_scenarios(spec, field_paths)
    return spec


def check_scenarios(spec: CampaignSpec, field_paths: Mapping[str, str] | None = None,
                    scenarios: Sequence[Scenario] | None = None) -> None:
    """Build every scenario's SimConfig and check what would otherwise fail only at run time.

    Raises:
        SpecError: naming the key path (a base key, or the factor) and the scenario.
    """
    paths = dict(field_paths or {})
    for name, p in spec.factor_paths.items():
        if name.startswith('mpc.'):
            paths[name] = p
    paths.update({'sim.delta0': spec.factor_paths.get('delta0', 'base.sim'),
                  'sim.duration': 'base.sim.duration', 'sim.dt': 'base.sim.dt'})
    plaus = PlausibilityParams()
    theorem: dict[tuple[Any, ...], StabilitySet | SpecError] = {}
    for sc in (scenarios if scenarios is not None else spec.scenarios()):
        where = f'scenario {sc.id} {sc.as_dict()}'
        varied = ', '.join(spec.factor_paths.values()) or 'base'
        try:
            cfg = spec.config(sc)
        except ParameterError as err:
            e = _located(err, paths, varied)
            raise SpecError(f'{e} ({where})') from err
        except TypeError as err:  # a string where a number belongs, say
            raise SpecError(f'{varied}: {err} ({where})') from err
        key = (cfg.vessel, cfg.guidance.u_d, cfg.stability)
        if cfg.delta_mode == 'mpc':
            if key not in theorem:
                theorem[key] = _theorem(cfg, spec)
            got = theorem[key]
            if isinstance(got, SpecError):
                raise got
            st = cfg.stability
            if not st.delta1 <= cfg.delta0 <= st.delta2:
                raise SpecError(
                    f"{spec.factor_paths.get('delta0', 'base.sim')}: Delta(0) = {cfg.delta0} m "
                    f'must lie in [Delta1, Delta2] = [{st.delta1}, {st.delta2}] (11) for the MPC '
                    f'({where})')
        speed = math.hypot(cfg.u0 if cfg.u0 is not None else cfg.guidance.u_d, cfg.v0)
        if speed > plaus.max_speed or abs(cfg.r0) > plaus.max_yaw_rate:
            raise SpecError(
                f'{spec.factor_paths.get("u0", "base")}: the initial speed {speed:.4g} m/s or '
                f'yaw rate {cfg.r0:.4g} rad/s exceeds what the autopilot accepts '
                f'(plausibility.max_speed = {plaus.max_speed}, max_yaw_rate = '
                f'{plaus.max_yaw_rate}) ({where})')


def _theorem(cfg: SimConfig, spec: CampaignSpec) -> StabilitySet | SpecError:
    """Assumption 1 and Theorem 1 on the nominal model; the error names the key to blame:
    the vessel's entries the spec changed when the default vessel passes, else stability.*"""
    try:
        return StabilitySet(VesselModel(cfg.vessel), cfg.guidance.u_d, cfg.stability)
    except ParameterError as err:
        changed = list(spec.base.get('vessel', {}))
        blame = ''
        if changed:
            try:
                StabilitySet(VesselModel(VesselParams()), cfg.guidance.u_d, cfg.stability)
                blame = ', '.join(f'base.vessel.{k}' for k in changed)
            except ParameterError:
                pass
        if not blame:
            head = str(err).split(' ', 1)[0]
            if head.startswith('stability.'):
                blame = f'base.{head}'
            elif 'u_d' in str(err) or 'Assumption 1' in str(err):
                blame = 'base.guidance.u_d' if 'u_d' in spec.base.get('guidance', {}) else \
                    'base.vessel'
            else:
                blame = 'base.stability'
        return SpecError(f'{blame}: the model breaks Theorem 1: {err}')

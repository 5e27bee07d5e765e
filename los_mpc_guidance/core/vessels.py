"""Vessel model files (``config/vessels/<name>.yaml``): the model, its speed and its lookahead.

A vessel file gives, each number as ``{value: x, unit: '...', source: '...'}``:

- ``model``: every field of :class:`~.model.VesselParams` (the 3-DOF model (2) in the original
  body frame, linear damping, actuator limits);
- ``guidance``: ``u_d`` (required) and optionally the autopilot gains ``k_u, k_psi, k_r`` of
  (4)-(5) and the ILOS gain (:class:`~.guidance.GuidanceParams`);
- ``stability``: ``delta1, delta2`` (required), optionally ``delta0`` (Delta(0), default
  6.0 m clamped into ``[delta1, delta2]``), ``delta_bar``, ``alpha``
  (:class:`~.stability.StabilityParams`);
- ``mpc``: optionally ``k_y``, the convergence weight of the cost (23) (1/s);
- ``plausibility``: optionally ``max_speed`` (m/s), ``max_yaw_rate`` (rad/s),
  ``jump_tolerance`` (m) of the odometry gate (:class:`~.plausibility.PlausibilityParams`),
  for a vessel faster than its defaults allow.

plus ``name``, ``title``, ``length`` (m), ``references`` and ``notes``. :func:`load_vessel`
refuses an unknown key, a number that is not finite or has no source, and a combination that
lets the odometry gate drop the vessel's own motion (:func:`~.plausibility.check_vessel`),
breaks Assumption 1 (``X(u_d) < 0``, ``Y(u_d) < 0``) or Theorem 1 (``2 X_d / Y_d < delta1 <
delta2``, with ``X_d = -X(u_d)``, ``Y_d = -Y(u_d)`` of (3b) computed from the model at u_d), or
that asks for a speed the surge limit cannot hold (``d11 u_d <= max_thrust_u``). Every error
names the file, the key and the rule.

``docs/vessels.md`` describes the two files shipped (Cybership II and the Otter USV).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..errors import ParameterError
from .guidance import GuidanceParams
from .model import VesselModel, VesselParams
from .mpc import MpcParams
from .plausibility import PlausibilityParams, check_vessel
from .stability import StabilityParams, StabilitySet

PACKAGE = 'los_mpc_guidance'

#: the number entries of each section: (allowed, required)
_SECTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    'model': (tuple(f.name for f in dataclasses.fields(VesselParams)),
              tuple(f.name for f in dataclasses.fields(VesselParams))),
    'guidance': (('u_d', 'k_u', 'k_psi', 'k_r', 'ilos_gain'), ('u_d',)),
    'stability': (('delta1', 'delta2', 'delta0', 'delta_bar', 'alpha'), ('delta1', 'delta2')),
    'mpc': (('k_y',), ()),
    'plausibility': (('max_speed', 'max_yaw_rate', 'jump_tolerance'), ()),
}
_TOP = ('name', 'title', 'length', 'beam', 'references', 'notes', 'model', 'guidance', 'stability', 'mpc',
        'plausibility')
_NUMBER_KEYS = ('value', 'unit', 'source')
#: Delta(0) when the file gives none (the paper's, clamped into [delta1, delta2])
DEFAULT_DELTA0 = 6.0


@dataclass(frozen=True)
class VesselSpec:
    """One vessel file, validated: the model, the guidance and stability parameters, sources.

    ``bound`` is Theorem 1's ``2 X_d / Y_d`` (m) at ``u_d``; ``x_u, y_u`` are ``X(u_d)`` (m/s)
    and ``Y(u_d)`` (1/s) of (3b). ``sources`` maps
    ``'section.key'`` to the source text of that number, ``units`` to its unit.
    """

    name: str
    title: str
    path: Path
    params: VesselParams
    guidance: GuidanceParams
    stability: StabilityParams
    delta0: float  # m
    mpc_changes: Mapping[str, float]  # MpcParams fields the file sets (k_y)
    x_u: float
    y_u: float
    bound: float  # m
    length: float | None = None  # m
    beam: float | None = None  # m
    sources: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    references: tuple[str, ...] = ()
    notes: str = ''
    #: PlausibilityParams fields the file sets (max_speed, ...)
    plausibility_changes: Mapping[str, float] = field(default_factory=dict)

    @property
    def plausibility(self) -> PlausibilityParams:
        """The odometry gate's bounds: the defaults with the file's changes."""
        return PlausibilityParams(**dict(self.plausibility_changes))

    @property
    def u_d(self) -> float:
        return self.guidance.u_d

    @property
    def delta1(self) -> float:
        return self.stability.delta1

    @property
    def delta2(self) -> float:
        return self.stability.delta2

    def model(self) -> VesselModel:
        return VesselModel(self.params)

    def mpc_params(self, **changes: Any) -> MpcParams:
        """:class:`~.mpc.MpcParams` with the file's weights, then ``changes``."""
        args: dict[str, Any] = dict(self.mpc_changes)
        args.update(changes)
        return MpcParams(**args)

    def sim_changes(self) -> dict[str, Any]:
        """The :class:`~.simulation.SimConfig` fields this vessel sets: ``vessel``,
        ``guidance``, ``stability``, ``mpc``, ``delta0`` and ``plausibility`` if the file sets
        it (``SimConfig(**spec.sim_changes(), ...)``)."""
        out: dict[str, Any] = {'vessel': self.params, 'guidance': self.guidance,
                               'stability': self.stability, 'mpc': self.mpc_params(),
                               'delta0': self.delta0}
        if self.plausibility_changes:
            out['plausibility'] = self.plausibility
        return out

    def ros_parameters(self) -> dict[str, float]:
        """The values as flat ROS parameter names of config/guidance.yaml's ``/**`` block
        (``vessel.m11``, ..., ``guidance.u_d``, ..., ``stability.delta1``, ...) plus
        ``delta0``, and ``mpc.k_y``, ``plausibility.*`` and the hull marker's ``hull.length``
        and ``hull.beam`` where the file sets them."""
        out: dict[str, float] = {}
        for f in dataclasses.fields(VesselParams):
            out[f'vessel.{f.name}'] = float(getattr(self.params, f.name))
        for name in ('u_d', 'k_u', 'k_psi', 'k_r', 'ilos_gain'):
            out[f'guidance.{name}'] = float(getattr(self.guidance, name))
        for name in ('delta1', 'delta2', 'delta_bar', 'alpha'):
            out[f'stability.{name}'] = float(getattr(self.stability, name))
        out['delta0'] = self.delta0
        for name, value in self.mpc_changes.items():
            out[f'mpc.{name}'] = float(value)
        for name, value in self.plausibility_changes.items():
            out[f'plausibility.{name}'] = float(value)
        if self.length is not None:  # the plant's hull marker (nodes/hull.py)
            out['hull.length'] = self.length
        if self.beam is not None:
            out['hull.beam'] = self.beam
        return out


def vessel_dirs() -> list[Path]:
    """Where vessel names are looked up, in order: the source tree's ``config/vessels`` (if
    this module runs from a checkout), then ``share/los_mpc_guidance/config/vessels`` under
    each ``AMENT_PREFIX_PATH`` entry."""
    dirs = []
    src = Path(__file__).resolve().parents[2] / 'config' / 'vessels'
    if src.is_dir():
        dirs.append(src)
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            d = Path(prefix) / 'share' / PACKAGE / 'config' / 'vessels'
            if d.is_dir() and d not in dirs:
                dirs.append(d)
    return dirs


def vessel_names() -> list[str]:
    """The names of the vessel files found by :func:`vessel_dirs`."""
    return sorted({p.stem for d in vessel_dirs() for p in d.glob('*.yaml')})


def resolve_vessel(name_or_path: str | Path) -> Path:
    """The file of a vessel name (``'otter'``) or a path to a ``.yaml`` file.

    Raises:
        ParameterError: no such file, naming the names known.
    """
    s = str(name_or_path)
    p = Path(s)
    if p.suffix in ('.yaml', '.yml') or os.sep in s or p.is_file():
        if not p.is_file():
            raise ParameterError(f'vessel file {s} does not exist')
        return p
    for d in vessel_dirs():
        cand = d / f'{s}.yaml'
        if cand.is_file():
            return cand
    raise ParameterError(f'unknown vessel {s!r}: no {s}.yaml in '
                         f'{[str(d) for d in vessel_dirs()]} (known: {vessel_names()})')


def _number(src: str, key: str, entry: Any) -> tuple[float, str, str]:
    """``(value, unit, source)`` of one ``{value, unit, source}`` entry."""
    if not isinstance(entry, Mapping):
        raise ParameterError(f'{src}: {key} must be a mapping {{value: <number>, unit: <text>, '
                             f'source: <text>}} (every number needs its source); got {entry!r}')
    extra = sorted(set(entry) - set(_NUMBER_KEYS))
    if extra:
        raise ParameterError(f'{src}: unknown key {key}.{extra[0]} (known: '
                             f'{list(_NUMBER_KEYS)})')
    if 'value' not in entry:
        raise ParameterError(f'{src}: {key}.value is missing')
    value = entry['value']
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{src}: {key} = {value!r} must be a number')
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f'{src}: {key} = {value!r} must be a finite number')
    source = entry.get('source')
    if not (isinstance(source, str) and source.strip()):
        raise ParameterError(f'{src}: {key}.source is missing or empty (every number needs '
                             'its source)')
    unit = entry.get('unit', '')
    if not isinstance(unit, str):
        raise ParameterError(f'{src}: {key}.unit = {unit!r} must be text')
    return value, unit, source


def vessel_from_mapping(doc: Any, source: str, path: Path | None = None) -> VesselSpec:
    """A :class:`VesselSpec` from a parsed vessel file (``source`` names it in errors).

    Raises:
        ParameterError: naming ``source``, the key and the rule it breaks.
    """
    src = source
    if not isinstance(doc, Mapping):
        raise ParameterError(f'{src}: a vessel file must be a mapping with the keys {list(_TOP)}; '
                             f'got {type(doc).__name__}')
    extra = sorted(str(k) for k in set(doc) - set(_TOP))
    if extra:
        raise ParameterError(f'{src}: unknown key {extra[0]} (known: {list(_TOP)})')
    name = doc.get('name')
    if not (isinstance(name, str) and name.strip()):
        raise ParameterError(f'{src}: name is missing or not text')
    title = doc.get('title', '')
    notes = doc.get('notes', '')
    if not isinstance(title, str) or not isinstance(notes, str):
        raise ParameterError(f'{src}: title and notes must be text')
    refs = doc.get('references', [])
    if not (isinstance(refs, list) and all(isinstance(r, str) for r in refs)):
        raise ParameterError(f'{src}: references must be a list of text')

    values: dict[str, dict[str, float]] = {}
    sources: dict[str, str] = {}
    units: dict[str, str] = {}
    for section, (allowed, required) in _SECTIONS.items():
        block = doc.get(section, {} if not required else None)
        if block is None:
            raise ParameterError(f'{src}: section {section} is missing (needs {list(required)})')
        if not isinstance(block, Mapping):
            raise ParameterError(f'{src}: {section} must be a mapping; got {block!r}')
        extra = sorted(str(k) for k in set(block) - set(allowed))
        if extra:
            raise ParameterError(f'{src}: unknown key {section}.{extra[0]} (known: '
                                 f'{list(allowed)})')
        missing = [k for k in required if k not in block]
        if missing:
            raise ParameterError(f'{src}: {section}.{missing[0]} is missing (required: '
                                 f'{list(required)})')
        values[section] = {}
        for key, entry in block.items():
            v, unit, text = _number(src, f'{section}.{key}', entry)
            values[section][key] = v
            sources[f'{section}.{key}'] = text
            units[f'{section}.{key}'] = unit
    size: dict[str, float | None] = {'length': None, 'beam': None}
    for key in size:
        if key in doc:
            v, units[key], sources[key] = _number(src, key, doc[key])
            if not v > 0.0:
                raise ParameterError(f'{src}: {key} = {v} must be > 0 (m)')
            size[key] = v
    length = size['length']

    try:
        params = VesselParams(**values['model'])
        guidance = GuidanceParams(**values['guidance'])
    except ParameterError as err:
        raise ParameterError(f'{src}: {err}') from err
    model = VesselModel(params)
    u_d = guidance.u_d
    x_u, y_u = float(model.X(u_d)), float(model.Y(u_d))
    if not x_u < 0.0:
        raise ParameterError(f'{src}: Assumption 1 needs X(u_d) < 0; the model gives '
                             f'X({u_d}) = {x_u:.6g}')
    if not y_u < 0.0:
        raise ParameterError(f'{src}: Assumption 1 needs Y(u_d) < 0; the model gives '
                             f'Y({u_d}) = {y_u:.6g}')
    bound = 2.0 * x_u / y_u  # 2 X_d / Y_d
    st = values['stability']
    if not st['delta1'] > bound:
        raise ParameterError(
            f'{src}: stability.delta1 = {st["delta1"]} breaks Theorem 1: Delta1 must exceed '
            f'2 X_d / Y_d = {bound:.4f} m at u_d = {u_d} m/s (X_d = {-x_u:.4f}, Y_d = '
            f'{-y_u:.4f} 1/s, from the model)')
    if not st['delta2'] > st['delta1']:
        raise ParameterError(f'{src}: stability.delta2 = {st["delta2"]} breaks Theorem 1: '
                             f'Delta2 must exceed Delta1 = {st["delta1"]}')
    delta0 = st.pop('delta0', min(max(DEFAULT_DELTA0, st['delta1']), st['delta2']))
    if not st['delta1'] <= delta0 <= st['delta2']:
        raise ParameterError(f'{src}: stability.delta0 = {delta0} breaks (11): Delta(0) must lie '
                             f'in [delta1, delta2] = [{st["delta1"]}, {st["delta2"]}]')
    stability = StabilityParams(**st)
    try:
        StabilitySet(model, u_d, stability)  # delta_bar > 0, 0 < alpha < 1
    except ParameterError as err:
        raise ParameterError(f'{src}: {err}') from err
    surge = params.d11 * u_d
    if not surge <= params.max_thrust_u:
        raise ParameterError(
            f'{src}: guidance.u_d = {u_d} m/s needs the steady surge force d11 u_d = '
            f'{surge:.4g} N, above model.max_thrust_u = {params.max_thrust_u} N (the vessel '
            'cannot hold that speed)')
    mpc_changes = dict(values['mpc'])
    plausibility_changes = dict(values['plausibility'])
    try:
        MpcParams(**mpc_changes)
        check_vessel(params, PlausibilityParams(**plausibility_changes))
    except ParameterError as err:
        raise ParameterError(f'{src}: {err}') from err
    return VesselSpec(name=name, title=title, path=path if path is not None else Path(source),
                      params=params, guidance=guidance, stability=stability, delta0=delta0,
                      mpc_changes=mpc_changes, x_u=x_u, y_u=y_u, bound=bound, length=length,
                      beam=size['beam'],
                      sources=sources, units=units, references=tuple(refs), notes=notes,
                      plausibility_changes=plausibility_changes)


def load_vessel(name_or_path: str | Path) -> VesselSpec:
    """The vessel of a name (``'cybership2'``, ``'otter'``: ``config/vessels/<name>.yaml``) or
    of a file path, validated (module docstring).

    Raises:
        ParameterError: the file is missing or unreadable, or breaks a rule; the message names
            the file, the key and the rule.
    """
    import yaml
    p = resolve_vessel(name_or_path)
    try:
        doc = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ParameterError(f'{p}: cannot read the vessel file: {err}') from err
    return vessel_from_mapping(doc, str(p), p)

"""The headless twin of a stack run: a :class:`SimConfig` from the stack's own parameter files.

``twin_config([config/guidance.yaml, overlay.yaml], duration)`` reads the ``/**`` block and the
``vessel_plant``, ``autopilot`` and ``mpc_planner`` blocks (later files and node blocks win, as
with rcl's ``--params-file``) and returns the :meth:`SimConfig.stack_twin` that runs what those
nodes run: the plant's step, integrator, initial state and current (converted as the plant node
converts them), the autopilot's rate, Delta(0), clamp, timeouts and route (``route.*``, as the
autopilot reads it; a route given on ``guidance/route`` during a run has no twin), the
planner's MPC settings, the plant's odometry noise (``noise.*``). A node given ``vessel.file``
gets that vessel's values for the names it sets, as the node does (nodes/params.py).
No ROS import: the YAML is read as plain data.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable

import yaml

from ..core import frames
from ..core.guidance import GuidanceParams
from ..core.model import VesselParams
from ..core.model import VesselModel
from ..core.mpc import LosMpc, MpcParams
from ..core.noise import NoiseParams
from ..core.plausibility import PlausibilityParams
from ..core.route import Route
from ..core.simulation import SimConfig
from ..core.stability import StabilityParams
from ..core.tick_policy import PlannerSettings, planner_mpc
from ..errors import ParameterError


def _merge(into: dict[str, Any], new: dict[str, Any]) -> None:
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def node_parameters(files: Iterable[Path], node: str, vessel: str | None = None
                    ) -> dict[str, Any]:
    """The nested parameters ``node`` gets from ``files`` (``/**`` then its own block, per file
    in order; ``vessel``: a ``vessel.file`` given after them); with ``vessel.file`` set, that
    vessel's values replace the files' for the names
    the vessel sets (:func:`apply_vessel_file`)."""
    out: dict[str, Any] = {}
    for f in files:
        doc = yaml.safe_load(Path(f).read_text()) or {}
        for block in ('/**', node, '/' + node):
            params = (doc.get(block) or {}).get('ros__parameters') or {}
            _merge(out, params)
    if vessel is not None:
        v = out.get('vessel')
        if not isinstance(v, dict):
            v = out['vessel'] = {}
        v['file'] = vessel
    return apply_vessel_file(out)


def apply_vessel_file(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` (nested, one node's) with the values of its ``vessel.file``
    (:meth:`~..core.vessels.VesselSpec.ros_parameters`) put in, as the node does at start-up."""
    name = (params.get('vessel') or {}).get('file') if isinstance(params.get('vessel'),
                                                                  dict) else None
    if not name:
        return params
    from ..core.vessels import load_vessel
    for dotted, value in load_vessel(str(name)).ros_parameters().items():
        *path, last = dotted.split('.')
        d = params
        for k in path:
            d = d.setdefault(k, {})
        d[last] = value
    return params


def _group(cls: type, values: dict[str, Any] | None) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in (values or {}).items() if k in names})


def twin_config(files: Iterable[Path], duration: float, vessel: str | None = None
                ) -> SimConfig:
    """The :class:`SimConfig` of the stack started with these parameter files; ``vessel``
    (a vessel name or file): as ``scripts/run_stack.sh --vessel`` starts it, every node with
    ``vessel.file`` and the plant at the vessel's ``u_d``."""
    files = list(files)
    plant = node_parameters(files, 'vessel_plant', vessel)
    ap = node_parameters(files, 'autopilot', vessel)
    planner = node_parameters(files, 'mpc_planner', vessel)
    if vessel is not None:
        plant.setdefault('initial', {})['u'] = plant['guidance']['u_d']
    ini = plant.get('initial', {})
    x, y = frames.enu_to_ned_position(float(ini.get('x', 0.0)), float(ini.get('y', -4.0)))
    u, v, r = frames.flu_to_frd_velocity(float(ini.get('u', 0.2)), float(ini.get('v', 0.0)),
                                         float(ini.get('r', 0.0)))
    psi = frames.yaw_enu_to_psi_ned(float(ini.get('yaw', 0.0)))
    cur = plant.get('current', {})
    cx, cy = float(cur.get('x', 0.0)), float(cur.get('y', 0.0))
    current = None if cx == 0.0 and cy == 0.0 else frames.enu_to_ned_position(cx, cy)
    path = frames.EnuPath(**{k: float(v) for k, v in (ap.get('path') or {}).items()}).to_ned()
    odom_rate = float(plant.get('odom_rate', 50.0))
    if float(ap.get('control_rate', odom_rate)) != odom_rate:
        raise ParameterError('the twin of a lockstep run needs autopilot.control_rate = '
                             f'vessel_plant.odom_rate ({odom_rate} Hz): the autopilot steps on '
                             'each odometry message')
    rt = ap.get('route') or {}
    route = (Route.from_mapping(rt, 'autopilot parameters')
             if rt.get('waypoints') else None)
    return SimConfig.stack_twin(
        route=route,
        duration=duration, dt=float(plant.get('dt', 0.005)),
        plant_integrator=str(plant.get('integrator', 'euler')), control_rate=odom_rate,
        delta0=float(ap.get('delta0', 6.0)), clamp_per_step=ap.get('clamp_per_step', True),
        mu_timeout=float(ap.get('mu_timeout', 2.5)), odom_timeout=float(ap.get('odom_timeout', 0.5)),
        initial_ned=(x, y, psi, u, v, r), path=path,
        vessel=_group(VesselParams, ap.get('vessel')),
        plant_vessel=_group(VesselParams, plant.get('vessel')), current_ned=current,
        guidance=_group(GuidanceParams, ap.get('guidance')),
        stability=_group(StabilityParams, ap.get('stability')),
        mpc=_group(MpcParams, planner.get('mpc')),
        plausibility=_group(PlausibilityParams, ap.get('plausibility')),
        noise=_group(NoiseParams, plant.get('noise')))


def twin_backend(files: Iterable[Path], vessel: str | None = None) -> str:
    """The ``mpc_backend`` the planner of the stack started with these files runs."""
    planner = node_parameters(list(files), 'mpc_planner', vessel)
    return str(planner.get('mpc_backend', PlannerSettings().mpc_backend))


def twin_mpc(cfg: SimConfig, backend: str) -> LosMpc:
    """The twin's MPC (for ``simulate(cfg, mpc=...)``): the planner's, on ``backend``
    (:func:`twin_backend`), its native code compiled before the run."""
    return planner_mpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc, backend)

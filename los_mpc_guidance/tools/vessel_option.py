"""The ``--vessel`` option of the headless tools: a vessel file applied to a :class:`SimConfig`.

``--vessel NAME|FILE`` (a name in ``config/vessels/`` or a path to a vessel ``.yaml``,
:mod:`los_mpc_guidance.core.vessels`) gives a run that vessel's model (the plant's, the
autopilot's and the MPC's prediction model: all the same), its ``u_d`` and autopilot gains, the
lookahead bounds of Theorem 1, the MPC weight ``k_y`` and the odometry gate's bounds it sets;
what the tool chose otherwise (the guidance mode, the MPC's discretisation, Delta(0) of a
constant run, currents, routes) stays. Without ``--vessel`` a tool runs exactly what it ran
before (``config/guidance.yaml``'s Cybership II).
"""

from __future__ import annotations

import argparse
import dataclasses

from ..core.simulation import SimConfig
from ..core.vessels import VesselSpec, load_vessel, vessel_names

HELP = ("the vessel: a name in config/vessels/ ({names}) or a path to a vessel .yaml "
        "(docs/vessels.md); default: config/guidance.yaml's Cybership II")


def add_vessel_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--vessel`` (default None)."""
    parser.add_argument('--vessel', default=None, metavar='NAME|FILE',
                        help=HELP.format(names=', '.join(vessel_names()) or 'none found'))


def load(name: str | None) -> VesselSpec | None:
    """The vessel of ``--vessel`` (None without it). Raises ParameterError naming the rule."""
    return None if name is None else load_vessel(name)


def apply_vessel(cfg: SimConfig, spec: VesselSpec | None, delta0: bool = False) -> SimConfig:
    """``cfg`` with ``spec``'s model (plant and nominal), guidance values (``cfg``'s guidance
    mode kept), stability bounds, ``k_y`` (``cfg``'s other MPC settings kept) and plausibility
    changes; with ``delta0`` also its Delta(0). ``spec`` None: ``cfg`` itself."""
    if spec is None:
        return cfg
    changes: dict[str, object] = {
        'vessel': spec.params, 'plant_vessel': None,
        'guidance': dataclasses.replace(spec.guidance, mode=cfg.guidance.mode),
        'stability': spec.stability,
        'mpc': dataclasses.replace(cfg.mpc, **dict(spec.mpc_changes))}
    if spec.plausibility_changes and cfg.plausibility is not None:
        changes['plausibility'] = dataclasses.replace(cfg.plausibility,
                                                      **dict(spec.plausibility_changes))
    if delta0:
        changes['delta0'] = spec.delta0
    return dataclasses.replace(cfg, **changes)  # type: ignore[arg-type]

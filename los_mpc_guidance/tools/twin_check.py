"""A recorded run against its headless twin: the cross-track error of every odometry message and
mu at every planner tick, compared by stamp (``los_mpc_bag twin``, ``scripts/run_stack.sh``).

The twin is :func:`~los_mpc_guidance.tools.twin.twin_config` of the run's parameter files,
simulated for the run's duration; the bag's ``odom`` goes through the same frame conversion
and path errors as the autopilot's, and ``guidance/mu_stamped`` carries each tick's stamp. A
lockstep run equals its twin to the bit; a free-running one does not (the planner's deadline).

Engines (:func:`check_twin`): ``auto`` (the default) simulates the twin on the compiled engine
(``simulate(engine='compiled')``, a fraction of the reference loop's time) where it runs the
configuration; a run bit-identical to that twin is reported so; otherwise (the compiled engine
does not run the options, or the run is not bit-identical to it: the compiled engine equals the
reference to the bit on this platform, elsewhere up to rounding) the reference twin decides, as
``engine='reference'`` always does. Either engine runs the MPC on the planner's own
``mpc_backend`` (the compiled engine's is the buffered one; the reference loop takes the
planner's, :func:`~.twin.twin_mpc`). The verdict is the reference's bit-identity check either
way: the compiled engine only answers it when it finds the run identical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from .. import contract as c
from ..bag.reader import Bag
from ..core import frames
from ..core.sim_types import SimConfig
from ..core.simulation import SimResult, simulate
from ..errors import InputError
from .twin import twin_backend, twin_config, twin_mpc

#: :func:`check_twin`'s engines
TWIN_ENGINES = ('auto', 'compiled', 'reference')

#: the issue's tolerances: y within 1e-6 m at every odometry, mu within 1e-6 m/s at every tick
Y_TOL_M = 1e-6
MU_TOL_MPS = 1e-6


@dataclass(frozen=True)
class TwinComparison:
    """How a recorded run compares with its twin."""

    odometry: int  # odometry messages compared (same stamp in both)
    odometry_missing: int  # twin instants without a recorded odometry message
    max_dy: float  # m
    ticks: int
    ticks_missing: int
    max_dmu: float  # m/s
    identical: bool  # every compared value bit-identical

    @property
    def equal(self) -> bool:
        """Within the tolerances, nothing missing."""
        return (self.odometry > 0 and self.odometry_missing == 0 and self.ticks_missing == 0
                and self.max_dy <= Y_TOL_M and self.max_dmu <= MU_TOL_MPS)

    def line(self) -> str:
        """The summary's one line."""
        what = ('equal to its headless twin' + (' (bit-identical)' if self.identical else '')
                if self.equal else 'DIFFERS from its headless twin')
        miss = ''
        if self.odometry_missing or self.ticks_missing:
            miss = (f'; missing in the bag: {self.odometry_missing} odometry, '
                    f'{self.ticks_missing} ticks')
        return (f'twin: {what}: {self.odometry} odometry, max |y - y_twin| = {self.max_dy:.3g} m; '
                f'{self.ticks} ticks, max |mu - mu_twin| = {self.max_dmu:.3g} m/s{miss}')


def _topic(bag: Bag, name: str) -> str | None:
    cands = [t for t in bag.topics if t == '/' + name or t.endswith('/' + name)]
    return cands[0] if len(cands) == 1 else None


@dataclass(frozen=True)
class Recorded:
    """What the twin check reads from a bag: odometry positions (NED, m) and each tick's mu
    (m/s), by stamp (ns)."""

    pos: dict[int, tuple[float, float]]
    mu: dict[int, float]


def compare(bag: Bag, twin: SimResult) -> TwinComparison:
    """Compare ``bag`` with the simulated ``twin`` by stamp."""
    return compare_recorded(read_recorded(bag), twin)


def read_recorded(bag: Bag) -> Recorded:
    """The bag's odometry positions and stamped mu (one read of the two topics)."""
    odom_topic, mu_topic = _topic(bag, c.ODOM), _topic(bag, c.MU_STAMPED)
    pos: dict[int, tuple[float, float]] = {}
    mu_rec: dict[int, float] = {}
    topics = [t for t in (odom_topic, mu_topic) if t is not None]
    for raw in bag.messages(topics=topics):
        m = bag.decode(raw)
        if raw.topic == odom_topic:
            p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            st = frames.enu_odometry_to_ned(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x,
                                            tw.linear.y, tw.angular.z)
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            pos.setdefault(ns, (st.x, st.y))
        elif len(m.data) >= 2:
            mu_rec.setdefault(int(round(float(m.data[0]) * 1e9)), float(m.data[1]))
    return Recorded(pos, mu_rec)


def compare_recorded(recorded: Recorded, twin: SimResult) -> TwinComparison:
    """Compare what a bag recorded with the simulated ``twin`` by stamp."""
    route = twin.config.route
    pos, mu_rec = recorded.pos, recorded.mu
    # y on the twin's active leg at each instant (a route), else on the path
    legs = twin.leg if route is not None and len(twin.leg) == len(twin.t) else None
    y_rec: dict[int, float] = {}
    for i, ti in enumerate(twin.t):
        ns = int(round(ti * 1e9))
        if ns in pos:
            path = route.legs[int(legs[i])] if legs is not None and route is not None \
                else twin.config.path
            y_rec[ns] = path.errors(*pos[ns])[1]
    dy, miss_y, same_y = _against(y_rec, twin.t, twin.cross_track)
    dmu, miss_mu, same_mu = _against(mu_rec, twin.sample_t, twin.sample_mu)
    return TwinComparison(len(dy), miss_y, max(dy, default=math.nan), len(dmu), miss_mu,
                          max(dmu, default=math.nan), same_y and same_mu and bool(dy))


def _against(recorded: dict[int, float], t: Iterable[float], values: Iterable[float]
             ) -> tuple[list[float], int, bool]:
    """(|recorded - twin| per twin instant found in the bag, instants missing, all equal)."""
    diffs: list[float] = []
    missing = 0
    same = True
    for ti, v in zip(t, values):
        got = recorded.get(int(round(ti * 1e9)))
        if got is None:
            missing += 1
            continue
        diffs.append(abs(got - v))
        same = same and got == v
    return diffs, missing, same


def compare_with_files(bag: Bag, params_files: Iterable[Path], duration: float,
                       vessel: str | None = None) -> TwinComparison:
    """:func:`compare` with the twin of the stack started with ``params_files`` (and
    ``vessel``, :func:`~.twin.twin_config`)."""
    files = list(params_files)
    cfg = twin_config(files, duration, vessel)
    return compare(bag, simulate(cfg, mpc=twin_mpc(cfg, twin_backend(files, vessel))))


def check_twin(bag: Bag, params_files: Iterable[Path], duration: float,
               engine: str = 'auto', vessel: str | None = None) -> tuple[TwinComparison, str]:
    """The run in ``bag`` against the twin of the stack started with ``params_files``: the
    comparison and the engine whose twin gave it (see the module docstring for ``engine``).

    Raises:
        ValueError: ``engine`` is not one of :data:`TWIN_ENGINES`, or ``'compiled'`` and the
            compiled engine does not run this configuration (the error names the option).
    """
    if engine not in TWIN_ENGINES:
        raise ValueError(f'twin engine = {engine!r} must be one of {list(TWIN_ENGINES)}')
    files = list(params_files)
    cfg: SimConfig = twin_config(files, duration, vessel)
    recorded = read_recorded(bag)
    if engine != 'reference':
        try:
            fast = simulate(cfg, engine='compiled')
        except (ValueError, InputError):
            if engine == 'compiled':
                raise
        else:
            result = compare_recorded(recorded, fast)
            if result.identical or engine == 'compiled':
                return result, 'compiled'
    # the reference loop with the planner's own MPC backend (the node's code, to the bit)
    return compare_recorded(recorded, simulate(cfg, mpc=twin_mpc(
        cfg, twin_backend(files, vessel)))), 'reference'


def duration_of(params_files: Iterable[Path]) -> float:
    """The plant's ``duration`` in the parameter files (the run's simulated seconds)."""
    from .twin import node_parameters
    d = float(node_parameters(list(params_files), 'vessel_plant').get('duration', 0.0))
    if not d > 0.0:
        raise ValueError('the parameter files set no vessel_plant duration: pass --duration')
    return d


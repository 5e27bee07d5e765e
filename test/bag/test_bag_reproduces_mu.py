"""The bag carries enough to reproduce the planner's decisions.

The rule: a planner configured from the run's parameter files and fed, tick by tick and in
order, the recorded ``odom`` and ``guidance/state`` of each tick's stamp computes the ``mu`` and
the admissible ``[low, high]`` that ``guidance/mu_stamped`` recorded at that tick, and the plan
over the horizon that ``guidance/predicted_delta`` recorded (Delta_k, k = 0..H_p), to the bit.

The run is the README's main job (``scripts/run_stack.sh`` with no option: 100 simulated s in
lockstep, recorded; test/conftest.py's ``main_job``, whose end to end outcome
test/dds/test_run_end.py checks). The pace is not the point: in lockstep the planner ticks on the
odometry and guidance/state of one stamp, a multiple of T_s, and solves to the end, so a tick's
inputs are exactly the two recorded messages of its stamp. The recorded inputs are decoded as
the node decodes them (frame conversion of ``odom``, the ``guidance/state`` record of
``contract.LAYOUTS``) and handed to the ROS-free core (``Planner.request``, then
``AnytimeMpc.solve`` without a budget) of a planner built from the run's parameter files
(``config/guidance.yaml`` and the script's ``run_params.yaml``) by the twin's YAML reader, not by
the node's parameter code. One solver takes the ticks in order: the
SQP warm-starts from the previous tick's solution, in the node as here. Equality is exact
(``==``): the same float code on the same inputs in the same order; anything else means an input
the bag does not carry, or a planner that does not do what its parameter files say.
"""

from __future__ import annotations


import numpy as np
import pytest
from lmg_install import REPO
from shared_runs import MAIN_JOB_BOUND_S, MainJob

from los_mpc_guidance import contract as c
from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.core.controller import GuidanceSnapshot
from los_mpc_guidance.core.frames import enu_odometry_to_ned
from los_mpc_guidance.core.guidance import StraightPath
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.mpc import LosMpc, MpcResult
from los_mpc_guidance.core.planner import AnytimeMpc, Planner
from los_mpc_guidance.tools.twin import twin_config

# lockstep: the result does not depend on the machine's pace (scripts/test.sh: the CPU-bound half)
pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

CONFIG = REPO / 'config' / 'guidance.yaml'
SIM_S = 100.0  # s, the main job's: 101 ticks; mu at its lower bound first, inside its interval
# from 17 s


def _ns(sec: int, nanosec: int) -> int:
    return int(sec) * 1_000_000_000 + int(nanosec)


@pytest.mark.timeout(MAIN_JOB_BOUND_S + 300)  # the main job's run, if this test is the first
def test_recorded_inputs_reproduce_every_recorded_mu(main_job: MainJob) -> None:
    assert main_job.returncode == 0, main_job.text
    params = [CONFIG, main_job.out / 'run_params.yaml']
    assert params[1].is_file(), main_job.text
    bag = open_bag(main_job.out / 'bag', strict=True)
    odom: dict[int, tuple[object, float]] = {}
    state: dict[int, tuple[GuidanceSnapshot, StraightPath | None]] = {}
    ticks: list[tuple[float, float, float, float]] = []
    plans: list[np.ndarray] = []  # guidance/predicted_delta, one per tick in order
    n_state = len(c.LAYOUTS[c.GUIDANCE_STATE])
    for raw in bag.messages(['/' + c.ODOM, '/' + c.GUIDANCE_STATE, '/' + c.MU_STAMPED,
                             '/' + c.PREDICTED_DELTA]):
        m = bag.decode(raw)
        if raw.topic == '/' + c.ODOM:
            s = m.header.stamp
            p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            # the node's odometry_state: stamp_seconds and the frame conversion
            odom[_ns(s.sec, s.nanosec)] = (
                enu_odometry_to_ned(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y,
                                    tw.angular.z),
                float(s.sec) + 1e-9 * float(s.nanosec))
        elif raw.topic == '/' + c.GUIDANCE_STATE:
            d = [float(v) for v in m.data]
            assert len(d) == n_state, (len(d), c.LAYOUTS[c.GUIDANCE_STATE])
            leg, switched, y_int, x0, y0, course = d[4:n_state]
            state[int(round(d[0] * 1e9))] = (
                GuidanceSnapshot(d[0], d[1], d[2], d[3], int(leg), switched != 0.0, y_int),
                StraightPath(x0, y0, course))
        elif raw.topic == '/' + c.PREDICTED_DELTA:
            plans.append(np.array(m.data, dtype=float))
        else:
            ticks.append(tuple(float(v) for v in m.data[:4]))  # type: ignore[arg-type]
    # every sample instant ticked once, at the planner's period, in order
    stamps = [t for t, *_ in ticks]
    assert stamps == [float(k) for k in range(int(SIM_S) + 1)], stamps[:5]
    assert len(plans) == len(ticks), (len(plans), len(ticks))

    cfg = twin_config(params, SIM_S)
    mpc = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc)
    anytime = AnytimeMpc(mpc)
    planner = Planner(mpc.stability, cfg.path, cfg.mpc.sample_time, cfg.mpc.horizon,
                      guidance=cfg.guidance)
    replayed, replanned = [], []
    for t, mu, low, high in ticks:
        ns = int(round(t * 1e9))
        assert ns in odom and ns in state, f'tick {t} s: its odometry or guidance/state ' \
            'is not in the bag'
        snap, line = state[ns]
        req = planner.request(t, odom[ns], snap, leg_path=line)
        assert not isinstance(req, MpcResult), (t, req.message)
        res = anytime.solve(req)
        assert res is not None
        replayed.append((t, float(res.mu), float(req.bounds.low), float(req.bounds.high)))
        replanned.append(np.asarray(res.predicted_delta, dtype=float))
    rec, rep = np.array(ticks), np.array(replayed)
    dmu = np.abs(rec[:, 1] - rep[:, 1])
    diff = [(r[0], r[1], p[1]) for r, p in zip(ticks, replayed) if r != p]
    # the plan: mu is on a bound of (11)-(12) at most ticks of this run (it shortens Delta at
    # the fastest rate allowed, then lengthens it at the fastest), where the cost (21) moves
    # it by rounding only; the cost decides the rest of the horizon, whose Delta_k the planner
    # publishes (guidance/predicted_delta, H_p + 1 values)
    dplan = [float(np.max(np.abs(a - b))) if a.shape == b.shape else np.inf
             for a, b in zip(plans, replanned)]
    plan_diff = [(t, d) for (t, *_), a, b, d in zip(ticks, plans, replanned, dplan)
                 if not np.array_equal(a, b)]
    print(f'{len(ticks)} ticks replayed from the bag: {len(diff)} differ in mu or [low, high] '
          f'(max |dmu| = {dmu.max():.3e} m/s), {len(plan_diff)} in the predicted Delta '
          f'(max {max(dplan):.3e} m)')
    assert not diff, (f'{len(diff)} of {len(ticks)} ticks differ, max |dmu| = {dmu.max():.3g} '
                      f'm/s; (tick, recorded mu, replayed mu): {diff[:5]}')
    assert not plan_diff, (f'{len(plan_diff)} of {len(ticks)} predicted Delta differ; (tick, '
                           f'max |difference| m): {plan_diff[:5]}')
    # the run did something: Delta shortened first (mu well below 0), then lengthened
    assert np.any(rec[:, 1] < -0.1) and np.any(rec[:, 1] > 0.05), rec[:, 1]

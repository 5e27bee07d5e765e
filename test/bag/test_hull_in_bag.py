"""The hull marker of a lockstep run over DDS: ``visualization/hull`` from the plant at
``hull.rate`` (10 Hz) of simulated time, recorded by default, with the pose of the odometry of
its stamp; the bag audit still says "bag complete", and the odometry is still bit-identical to
the headless twin (the marker feeds nothing back)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from los_mpc_guidance import contract as c
from los_mpc_guidance.bag.audit import audit_bag
from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.core import frames
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.testing import private_domain, run_stack
from los_mpc_guidance.tools.twin import twin_config

# lockstep: the counts and values do not depend on the machine's pace (scripts/test.sh: the
# CPU-bound half)
pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

CONFIG = REPO / 'config' / 'guidance.yaml'
SIM_S = 6.0   # s: 301 odometry steps, 61 markers
HULL = '/' + c.HULL


def _ns(stamp: object) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


def test_the_hull_marker_is_published_at_its_rate_and_lands_in_the_bag(tmp_path: Path) -> None:
    with private_domain() as dom:
        run = run_stack(SIM_S, workdir=tmp_path, domain=dom, config=CONFIG)
    assert run.bag is not None
    bag = open_bag(run.bag, strict=True)
    assert bag.topics[HULL].typename == 'visualization_msgs/msg/Marker'
    odom = {}
    for raw in bag.messages(['/' + c.ODOM]):
        m = bag.decode(raw)
        odom[_ns(m.header.stamp)] = m
    markers = [bag.decode(raw) for raw in bag.messages([HULL])]
    # 10 Hz of simulated time: every 5th of the 50-Hz odometry, from t = 0 to t = SIM_S
    stamps = [_ns(m.header.stamp) for m in markers]
    assert stamps == [k * 100_000_000 for k in range(int(SIM_S * 10) + 1)], stamps[:12]
    assert len(odom) == int(SIM_S * 50) + 1
    for m in markers:
        o = odom[_ns(m.header.stamp)]   # the odometry of the marker's stamp
        assert m.header.frame_id == o.header.frame_id == 'odom'
        assert (m.type, m.ns, len(m.points)) == (4, 'hull', 12)   # LINE_STRIP
        p, q = m.pose.position, m.pose.orientation
        op, oq = o.pose.pose.position, o.pose.pose.orientation
        assert (p.x, p.y, q.x, q.y, q.z, q.w) == (op.x, op.y, oq.x, oq.y, oq.z, oq.w)
        assert (m.points[0].x, m.points[0].y) == (1.255 / 2, 0.0)   # the stem, hull.length
    # the vessel moved and turned over the run: the markers follow it
    yaws = [frames.quaternion_to_yaw(m.pose.orientation.x, m.pose.orientation.y,
                                     m.pose.orientation.z, m.pose.orientation.w) for m in markers]
    assert max(yaws) - min(yaws) > 0.05 and markers[-1].pose.position.x > 0.5

    # the audit: every counted message is in the bag, the marker's counter included
    aud = audit_bag(bag)
    assert aud.complete, aud.line()
    assert aud.line() == 'bag complete'
    assert aud.topics[HULL].expected == aud.topics[HULL].recorded == len(markers)
    assert aud.topics[HULL].nodes == ('/vessel_plant',)

    # lockstep is still bit-identical to its twin
    twin = simulate(twin_config([CONFIG], SIM_S))
    msgs = [odom[k] for k in sorted(odom)]
    t = np.array([_ns(m.header.stamp) * 1e-9 for m in msgs])
    y = []
    for m in msgs:
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        st = frames.enu_odometry_to_ned(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y,
                                        tw.angular.z)
        y.append(twin.config.path.errors(st.x, st.y)[1])
    assert len(t) == len(twin.t) and np.allclose(t, twin.t, rtol=0.0, atol=1e-9)
    assert np.max(np.abs(np.array(y) - twin.cross_track)) == 0.0, 'bit-identical to the twin'

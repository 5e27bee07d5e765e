"""An independent DDS implementation (Cyclone DDS via PyPI ``cyclonedds``, hand-written IDL
types, DDS topics ``rt/<topic>``) receives correct odometry and mu from the running nodes."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from dds_helpers import Processes, stack_argv, wait_for, write_overlay

from los_mpc_guidance.core import frames
from los_mpc_guidance.core.simulation import SimConfig, simulate

pytestmark = pytest.mark.dds

# Cyclone on the loopback interface only (lo has no multicast here): unicast discovery to
# 127.0.0.1 with well-known participant ports, which is also how Fast DDS discovers with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
CYCLONE_XML = """<CycloneDDS><Domain id="any"><General>
<Interfaces><NetworkInterface name="lo"/></Interfaces><AllowMulticast>false</AllowMulticast>
</General><Discovery><ParticipantIndex>auto</ParticipantIndex>
<MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"""


def test_cyclone_dds_peer_receives_odometry_and_mu(procs: Processes, tmp_path: Path,
                                                   ros_domain_id: int) -> None:
    out = tmp_path / 'cyclone.json'
    procs.env['CYCLONEDDS_URI'] = CYCLONE_XML
    peer = procs.start('cyclone_peer', ['--python', sys.executable, str(Path(__file__).with_name(
        'cyclone_peer.py')), '--domain', str(ros_domain_id), '--seconds', '30', '--out',
        str(out)])
    # lockstep, so the comparison with the headless run below does not depend on the machine's
    # load (free-running at x2 beside two busy loops the heading was 0.056 rad off once); the
    # start barrier also waits for a third odom reader - the Cyclone peer, which the plant's
    # writer then has matched, so the peer gets the run from t = 0
    overlay = write_overlay(tmp_path / 'lockstep.yaml', {
        '/**': {'lockstep': {'enabled': True, 'timeout': 60.0}},
        'vessel_plant': {'publish_clock': True, 'duration': 60.0, 'wait_timeout': 60.0,
                         'wait_for_ready': 'autopilot,mpc_planner', 'wait_for_subscribers': 3}})
    for n in ('vessel_plant', 'autopilot', 'mpc_planner'):
        procs.start(n, stack_argv(overlay))
    wait_for(lambda: peer.poll() is not None, 45.0, 'the Cyclone peer to finish')
    assert peer.returncode == 0, procs.log('cyclone_peer')
    r = json.loads(out.read_text())
    odom, mu = r['odom'], r['mu']
    assert len(odom) >= 200, f'{len(odom)} odometry samples over Cyclone DDS'
    assert len(mu) >= 3, f'{len(mu)} mu samples over Cyclone DDS'
    first = odom[0]
    assert first['frame_id'] == 'odom' and first['child_frame_id'] == 'base_link'
    assert 0.0 <= first['t'] < 2.0  # the stack's simulated clock starts at 0
    # where the headless simulation of the same scenario says the vessel is: its path is the
    # NED x axis (along = x, cross-track y = +4 to starboard); ours runs along odom +x, so
    # x_enu = along, y_enu = -cross-track, yaw_enu = -psi_rel
    ref = simulate(SimConfig(duration=math.ceil(odom[-1]['t']) + 1.0))
    for smp in odom:
        along = float(np.interp(smp['t'], ref.t, ref.x))
        cross = float(np.interp(smp['t'], ref.t, ref.cross_track))
        assert (smp['x'], smp['y']) == pytest.approx((along, -cross), abs=0.05), smp
        psi = float(np.interp(smp['t'], ref.t, ref.psi))
        assert frames.quaternion_to_yaw(*smp['q']) == pytest.approx(-psi, abs=0.05)
        assert smp['u'] == pytest.approx(float(np.interp(smp['t'], ref.t, ref.u)), abs=0.01)
    for s in odom:
        assert math.sqrt(sum(c * c for c in s['q'])) == pytest.approx(1.0)
        assert abs(frames.quaternion_to_yaw(*s['q'])) < 1.0
    ts = [s['t'] for s in odom]
    # stamps never go back and advance in whole odometry periods (0.02 s; repeated stamps are
    # the plant holding t = 0 until the stack is up)
    steps = np.diff(ts)
    assert np.all(steps >= 0.0) and np.any(steps > 0.0)
    assert np.allclose(steps / 0.02, np.round(steps / 0.02), atol=1e-6)
    # the vessel turns towards the path (north: odom +y) and mu is a sane lookahead rate
    assert max(s['y'] for s in odom) > -4.0 and any(s['r'] > 0.0 for s in odom)
    assert all(math.isfinite(m) and abs(m) <= 10.0 for m in mu)
    assert mu[0] < 0.0  # far from the path the MPC shortens Delta first (paper, Fig. 3)

"""The nodes' endpoint contract (README, "Nodes and topics") and how parameter files combine
(README, "Parameters").

QoS: the graph (``get_publishers_info_by_topic`` / ``get_subscriptions_info_by_topic``, what
another process matching these endpoints sees) carries reliability and durability; DDS
discovery does not carry history and depth (the graph reports UNKNOWN and 0), so those are read
from the nodes' own endpoints (``Node.publishers`` / ``Node.subscriptions``).

Parameters: the nodes are built the way their executables build them (``rclpy.init(args=...)``
with the command line, then the node), in a context of the test's own domain.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
BE, REL = ReliabilityPolicy.BEST_EFFORT, ReliabilityPolicy.RELIABLE
VOL, TL = DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL
#: the high-rate inputs of each node (README: best effort, keep-last 1)
LATEST_INPUTS = {'vessel_plant': ['/cmd/surge', '/cmd/rudder'], 'autopilot': ['/odom'],
                 'mpc_planner': ['/odom', '/guidance/state']}
#: the lockstep handshake inputs (docs/topics.md: reliable, transient local, keep-all, so that a
#: flood from a foreign writer cannot push the trusted sample out of the queue)
LOCKSTEP_INPUTS = {'vessel_plant': ['/cmd/stamped', '/guidance/mu_stamped'],
                   'autopilot': ['/odom', '/guidance/mu_stamped'],
                   'mpc_planner': ['/odom', '/guidance/state']}
#: publishers outside the "every step" rule (README: keep-last 1, transient local), and rcl's own
OTHER_PUBLISHERS = {'/guidance/route_active', '/stack/ready', '/rosout', '/parameter_events'}


@pytest.fixture
def nodes(ros_context: Context, request: pytest.FixtureRequest) -> Iterator[list[Node]]:
    lockstep = request.param
    over = [Parameter('lockstep.enabled', value=lockstep)]
    built: list[Node] = []
    try:
        for cls in (VesselPlant, AutopilotNode, MpcPlanner):
            extra = [Parameter('publish_clock', value=True)] if cls is VesselPlant else []
            built.append(cls(context=ros_context, cli_args=['--ros-args', '--params-file',
                                                            str(CONFIG)],
                             parameter_overrides=over + extra))
        yield built
    finally:
        for n in built:
            n.destroy_node()


def _graph_qos(node: Node, topic: str, kind: str) -> Any:
    """The QoS the graph gives of ``node``'s ``kind`` endpoint on ``topic`` (as a peer sees it)."""
    infos = (node.get_subscriptions_info_by_topic(topic) if kind == 'sub'
             else node.get_publishers_info_by_topic(topic))
    mine = [i.qos_profile for i in infos if i.node_name == node.get_name()]
    assert len(mine) == 1, (node.get_name(), kind, topic, len(mine))
    return mine[0]


def _own(node: Node, topic: str, kind: str) -> Any:
    ends = [e for e in (node.subscriptions if kind == 'sub' else node.publishers)
            if e.topic_name == topic]
    assert len(ends) == 1, (node.get_name(), kind, topic)
    return ends[0].qos_profile


@pytest.mark.parametrize('nodes', [False, True], ids=['free_running', 'lockstep'],
                         indirect=True)
def test_endpoint_qos_is_the_documented_contract(nodes: list[Node]) -> None:
    lockstep = nodes[0].get_parameter('lockstep.enabled').value
    inputs = LOCKSTEP_INPUTS if lockstep else LATEST_INPUTS
    checked = 0
    for node in nodes:
        for topic in inputs[node.get_name()]:
            g, own = _graph_qos(node, topic, 'sub'), _own(node, topic, 'sub')
            if lockstep:
                want = (REL, TL, HistoryPolicy.KEEP_ALL)
                got = (g.reliability, g.durability, own.history)
            else:
                want = (BE, VOL, HistoryPolicy.KEEP_LAST, 1)
                got = (g.reliability, g.durability, own.history, own.depth)
            assert got == want, f'{node.get_name()} subscription {topic}: {got}, docs say {want}'
            checked += 1
        pubs = {p.topic_name for p in node.publishers} - OTHER_PUBLISHERS
        assert len(pubs) >= 3, (node.get_name(), pubs)
        for topic in sorted(pubs):
            g, own = _graph_qos(node, topic, 'pub'), _own(node, topic, 'pub')
            got = (g.reliability, g.durability, own.history, own.depth)
            want = (REL, TL if lockstep else VOL, HistoryPolicy.KEEP_LAST, 1000)
            assert got == want, f'{node.get_name()} publisher {topic}: {got}, docs: {want}'
            checked += 1
    assert checked >= 20


def _built(args: list[str], domain: int, cls: type) -> Any:
    """``cls`` built as its executable builds it: ``rclpy.init(args)``, then the node."""
    ctx = Context()
    rclpy.init(args=['node', '--ros-args', *args], context=ctx, domain_id=domain)
    try:
        node = cls(context=ctx)
        try:
            return {p: node.get_parameter(p).value
                    for p in ('mu_timeout', 'guidance.k_psi', 'vessel.d11', 'vessel.m11') if node.has_parameter(p)}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_params_file_beats_p_only_for_a_node_block_value(ros_domain_id: int) -> None:
    """README: "With rcl, a value in a parameter file wins over ``-p``". True for a value in a
    node's block of ``config/guidance.yaml`` (``autopilot: mu_timeout``); false for a value of
    its shared ``/**`` block (``guidance.k_psi``), where a ``-p`` given after the file wins.
    (rcl keeps ``-p`` under ``/**``; a node takes its entries key by key in the order the keys
    first appeared, a later value within a key replacing an earlier one.)"""
    cfg = ['--params-file', str(CONFIG)]
    p = ['-p', 'mu_timeout:=1.5', '-p', 'guidance.k_psi:=8.0']
    assert _built(cfg + p, ros_domain_id, AutopilotNode) == {
        'mu_timeout': 2.5, 'guidance.k_psi': 8.0, 'vessel.d11': 0.72, 'vessel.m11': 25.8}
    assert _built(p + cfg, ros_domain_id, AutopilotNode)['guidance.k_psi'] == 10.0


def test_model_mismatch_block_reaches_only_the_plant(tmp_path: Path, ros_domain_id: int) -> None:
    """README: a model-mismatch study puts other ``vessel:`` values in the ``vessel_plant``
    block, after ``/**``: the plant integrates them, the autopilot and the planner keep the
    shared (nominal) model."""
    f = tmp_path / 'mismatch.yaml'
    f.write_text('/**:\n  ros__parameters:\n    vessel: {d11: 0.72, m11: 25.8}\n'
                 'vessel_plant:\n  ros__parameters:\n    vessel: {d11: 0.9, m11: 30.0}\n')
    args = ['--params-file', str(CONFIG), '--params-file', str(f)]
    plant = _built(args, ros_domain_id, VesselPlant)
    assert (plant['vessel.d11'], plant['vessel.m11']) == (0.9, 30.0)
    for cls in (AutopilotNode, MpcPlanner):
        got = _built(args, ros_domain_id, cls)
        assert (got['vessel.d11'], got['vessel.m11']) == (0.72, 25.8), cls.__name__

"""Every run-time parameter set that ``los_mpc_fuzz``'s params phase sends, on every parameter of
every stack node, in process: each bad value of the parameter's type (NaN, inf, huge, the wrong
type), each rule break of ``fuzz.RULE_BREAKS`` and a ``use_sim_time`` toggle is refused with a
reason, and no value changes. (The fuzzer's DDS runs send a sample of these through the
parameter services: test/faults/test_fuzz_smoke.py.)"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.parameter import Parameter

from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner
from los_mpc_guidance.nodes.vessel_plant import VesselPlant
from los_mpc_guidance.tools.fuzz import NODE_NAMES, RULE_BREAKS, bad_values

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
NODES = {'vessel_plant': VesselPlant, 'autopilot': AutopilotNode, 'mpc_planner': MpcPlanner}


def _values(node: Any) -> dict[str, Any]:
    """Every parameter that has a value (``route.waypoints`` is declared with its type only)."""
    params = node._parameters  # noqa: SLF001 - every declared parameter
    return {nm: p.value for nm, p in params.items() if p.type_ != Parameter.Type.NOT_SET}


def _sets(node: Any) -> list[tuple[str, Any]]:
    """What the fuzzer's params phase sends to ``node`` with no limit (fuzz._fuzz_parameters)."""
    names = sorted(node._parameters)  # noqa: SLF001 - every declared parameter
    out: list[tuple[str, Any]] = []
    for nm, d in zip(names, node.describe_parameters(names)):
        if d.type == ParameterType.PARAMETER_NOT_SET:
            continue
        current = node._parameters[nm].value  # noqa: SLF001
        if nm == 'use_sim_time':
            out.append((nm, not current))
        out += [(nm, v) for v in RULE_BREAKS.get(nm, ())]
        out += [(nm, v) for v in bad_values(d.type, current)]
    return out


def test_the_sweep_covers_every_fuzzed_node() -> None:
    assert set(NODES) == set(NODE_NAMES)


@pytest.mark.parametrize('name', sorted(NODES))
def test_every_bad_run_time_set_is_refused_with_a_reason_and_changes_nothing(
        ros_context: Context, name: str) -> None:
    node = NODES[name](context=ros_context, cli_args=['--ros-args', '--params-file', str(CONFIG)])
    try:
        before = _values(node)
        sets = _sets(node)
        # every parameter with a value is swept (and those declared with a type only)
        assert set(before) <= {nm for nm, _ in sets}, set(before) - {nm for nm, _ in sets}
        assert len(sets) > 4 * len({nm for nm, _ in sets}), len(sets)
        bad = []
        for nm, value in sets:
            res = node.set_parameters([Parameter(nm, value=value)])[0]
            if res.successful:
                bad.append(f'{nm} = {value!r} ACCEPTED')
            elif not res.reason:
                bad.append(f'{nm} = {value!r} refused without a reason')
        assert bad == [], bad[:20]
        after = _values(node)
        changed = {nm: (before[nm], after[nm]) for nm in before if after[nm] != before[nm]
                   and after[nm] == after[nm]}  # (a NaN default equals nothing, itself neither)
        assert changed == {}, changed
        print(f'{name}: {len(sets)} run-time sets on {len(before)} parameters, all refused')
    finally:
        node.destroy_node()

"""The nodes' diagnostics name the vessel, not the node, as ``hardware_id`` (the namespace;
``cybership2`` in the root namespace), and print times with their microseconds."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node

from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.common import (DEFAULT_VESSEL_ID, Seconds, fmt_value,
                                           vessel_id)
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

from node_helpers import Spinner, wait_for

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
FILE_ARGS = ['--ros-args', '--params-file', str(CONFIG)]


def test_vessel_id_is_the_namespace_or_the_default() -> None:
    assert vessel_id('/') == DEFAULT_VESSEL_ID == 'cybership2'
    assert vessel_id('/vessel1') == 'vessel1'
    assert vessel_id('/fleet/v2') == 'fleet/v2'


def test_times_keep_their_microseconds_other_floats_six_digits() -> None:
    wall = 1797717694.646085  # a node-clock stamp of wall time, s
    assert fmt_value(Seconds(wall)) == '1797717694.646085'
    assert fmt_value(wall) == '1.79772e+09'  # a plain float: 6 significant digits
    assert fmt_value(Seconds(12.5)) == '12.500000'
    assert fmt_value(Seconds(math.nan)) == 'nan' and fmt_value(0.2) == '0.2'
    assert fmt_value(3) == '3' and fmt_value('-') == '-'


class Listener(Node):
    def __init__(self, context: Context) -> None:
        super().__init__('diag_values_listener', context=context)
        #: status name -> (hardware_id, values)
        self.last: dict[str, tuple[str, dict[str, str]]] = {}
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)
        self.create_subscription(DiagnosticArray, '/vessel1/diagnostics', self._on, 100)

    def _on(self, m: DiagnosticArray) -> None:
        for s in m.status:
            self.last[s.name] = (s.hardware_id, {kv.key: kv.value for kv in s.values})


def test_every_node_names_the_vessel_and_the_plant_prints_sim_time_fixed(
        ros_context: Context, spinner: Spinner) -> None:
    """Root namespace: every node's hardware_id is ``cybership2``; under ``/vessel1``:
    ``vessel1`` (the same for every node of that stack, never the node's name); the plant's
    ``sim_time`` with 6 decimals."""
    listener = spinner.add(Listener(ros_context))
    spinner.add(VesselPlant(context=ros_context, cli_args=FILE_ARGS))
    spinner.add(AutopilotNode(context=ros_context, cli_args=FILE_ARGS))
    spinner.add(MpcPlanner(context=ros_context, cli_args=FILE_ARGS, namespace='vessel1'))
    spinner.add(AutopilotNode(context=ros_context, cli_args=FILE_ARGS, namespace='vessel1'))
    names = {'/vessel_plant': 'cybership2', '/autopilot': 'cybership2',
             '/vessel1/mpc_planner': 'vessel1', '/vessel1/autopilot': 'vessel1'}
    wait_for(lambda: set(names) <= set(listener.last), 30.0,
             lambda: f'a status of every node: {sorted(listener.last)}')
    assert {n: listener.last[n][0] for n in names} == names
    sim_time = listener.last['/vessel_plant'][1]['sim_time']
    assert re.fullmatch(r'-?\d+\.\d{6}', sim_time), sim_time

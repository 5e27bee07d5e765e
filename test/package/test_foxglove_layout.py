"""The shipped Foxglove layout (config/foxglove/los_mpc_guidance.json) fits what the stack
records: every panel of the layout tree is configured, the 3D panel shows the odometry, the route,
the predicted path, the LOS point and the hull marker in ``odom``, and the plots read the ``data`` field of
Float64 topics the recorder records by default."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from los_mpc_guidance import contract

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / 'config' / 'foxglove' / 'los_mpc_guidance.json'


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def _recorded() -> set[str]:
    doc = yaml.safe_load((REPO / 'config' / 'guidance.yaml').read_text())
    topics = doc['mcap_recorder']['ros__parameters']['topics']
    return {t if t.startswith('/') else '/' + t for t in topics}


def test_the_layout_tree_and_the_panel_configs_are_the_same_panels() -> None:
    doc = json.loads(LAYOUT.read_text())
    assert sorted(_leaves(doc['layout'])) == sorted(doc['configById'])


def test_the_3d_panel_shows_the_guidance_topics_in_odom() -> None:
    doc = json.loads(LAYOUT.read_text())
    (scene,) = [c for k, c in doc['configById'].items() if k.startswith('3D!')]
    assert scene['followTf'] == 'odom'
    shown = {t for t, cfg in scene['topics'].items() if cfg['visible']}
    assert shown == {'/odom', '/guidance/route_active', '/guidance/predicted_path',
                     '/guidance/los_point', '/visualization/hull'}
    assert shown <= _recorded()


def test_the_plots_read_float64_data_of_recorded_topics() -> None:
    doc = json.loads(LAYOUT.read_text())
    plotted = [p['value'] for k, c in doc['configById'].items() if k.startswith('Plot!')
               for p in c['paths']]
    assert sorted(plotted) == sorted(['/guidance/cross_track_error.data',
                                      '/guidance/delta.data', '/guidance/mu.data'])
    for value in plotted:
        topic = value.rsplit('.', 1)[0]
        assert topic in _recorded(), topic
        assert contract.TYPES[topic.lstrip('/')] == 'std_msgs/msg/Float64', topic

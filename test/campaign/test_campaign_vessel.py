"""A campaign spec's ``vessel`` key: the vessel file's model, speed, gains, bounds and MPC weight
under the spec's own base blocks; a bad file refused naming the rule."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from los_mpc_guidance.campaign.spec import parse_spec
from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.errors import SpecError

OTTER = load_vessel('otter')


def _doc(**top) -> dict:
    doc = {'name': 't', 'seed': 1, 'base': {'sim': {'duration': 5.0}},
           'grid': {'delta_mode': ['mpc', 'constant']}}
    doc.update(top)
    return doc


def test_the_vessel_file_sets_the_base_and_the_spec_wins_where_it_sets_a_field() -> None:
    spec = parse_spec(_doc(vessel='otter'))
    cfg = spec.config(spec.scenarios()[0])
    assert cfg.vessel == OTTER.params
    assert cfg.guidance.u_d == 1.5 and cfg.guidance.k_psi == 1.0
    assert cfg.stability == OTTER.stability and cfg.mpc.k_y == 0.45
    doc = _doc(vessel='otter')
    doc['base']['stability'] = {'delta2': 20.0}
    doc['base']['mpc'] = {'k_y': 0.3}
    cfg = parse_spec(doc).config(parse_spec(doc).scenarios()[0])
    assert cfg.stability.delta2 == 20.0 and cfg.stability.delta1 == 4.0 and cfg.mpc.k_y == 0.3
    # without the key: the defaults (Cybership II)
    plain = parse_spec(_doc())
    assert plain.config(plain.scenarios()[0]).vessel == load_vessel('cybership2').params


def test_a_bad_vessel_is_refused_naming_the_rule(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match=r"^vessel: unknown vessel 'nosuch'"):
        parse_spec(_doc(vessel='nosuch'))
    with pytest.raises(SpecError, match=r'^vessel = 3 must be a vessel name'):
        parse_spec(_doc(vessel=3))
    doc = yaml.safe_load(OTTER.path.read_text())
    doc['stability']['delta1']['value'] = 1.4
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(SpecError, match=r'^vessel: .*breaks Theorem 1: Delta1 must exceed'):
        parse_spec(_doc(vessel=str(bad)))

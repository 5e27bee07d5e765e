"""Regenerate ``golden_run/`` beside this file: a 70-s lockstep run of los_mpc_guidance's stack
with its default parameters, recorded (the example's regression baseline): the stamped
records and the diagnostics only, to keep it small.

    . scripts/env.sh && python examples/lmg_monitor/test/data/make_golden_run.py
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from los_mpc_guidance.testing import assert_bag_complete, private_domain, run_stack

OUT = Path(__file__).resolve().parent / 'golden_run'


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp, private_domain() as dom:
        result = run_stack(70.0, workdir=Path(tmp), domain=dom,
                           params={'mcap_recorder': {'topics': [
                               'cmd/stamped', 'guidance/state', 'guidance/mu_stamped',
                               '/diagnostics']}})
        assert result.run is not None and result.bag is not None
        assert_bag_complete(result.run)
        if OUT.exists():
            shutil.rmtree(OUT)
        shutil.copytree(result.bag, OUT)
    print(f'wrote {OUT}')


if __name__ == '__main__':
    main()

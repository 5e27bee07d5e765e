"""Test your stack with this package: start the guidance stack, replay bags, assert on runs.

The public, stable testing API (README, "Testing your stack with this package")::

    from los_mpc_guidance.testing import (
        private_domain, run_stack, replaying, read_run,
        assert_settles, assert_no_violations, assert_bag_complete, assert_close_to)

    def test_my_monitor(tmp_path):
        with private_domain() as dom:
            result = run_stack(60.0, workdir=tmp_path, domain=dom)   # lockstep, recorded
        assert_bag_complete(result.run)
        assert_settles(result.run, band_m=0.05, by_s=60.0)

- :func:`private_domain`: a ``ROS_DOMAIN_ID`` of the test's own, loopback discovery.
- :func:`run_stack`: plant, autopilot and planner (lockstep by default, parameter overrides as a
  dict or a YAML file, the recorder optional) for a simulated time; returns a
  :class:`StackRun` with the bag and the :class:`RunData`; never leaves a process behind.
- :func:`replaying`: publishes a bag into a private domain while the block runs.
- :func:`read_run`: a bag as :class:`RunData` (series, ticks, metrics, audit).
- assertions with readable failures; :func:`first_divergence` names where two runs part.

The pytest plugin (entry point ``pytest11``: ``los_mpc_guidance``) gives the fixtures
``lmg_domain``, ``lmg_stack``, ``lmg_replay`` and ``lmg_bag_dir`` built on these.
"""

from .asserts import (DEFAULT_TOLERANCES, Divergence, assert_bag_complete, assert_close_to,
                      assert_no_violations, assert_settles, first_divergence)
from .replay import Replay, replaying
from .run import RunData, Series, Ticks, read_run
from .stack import Domain, StackError, StackRun, private_domain, run_stack

__all__ = [
    'DEFAULT_TOLERANCES', 'Divergence', 'Domain', 'Replay', 'RunData', 'Series', 'StackError',
    'StackRun', 'Ticks', 'assert_bag_complete', 'assert_close_to', 'assert_no_violations',
    'assert_settles', 'first_divergence', 'private_domain', 'read_run', 'replaying', 'run_stack',
]

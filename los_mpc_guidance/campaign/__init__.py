"""Campaigns: many headless runs of the core from one spec (issue 12).

ROS-free like the core. :mod:`.spec` parses and validates a campaign spec and expands it into
deterministic :class:`~.spec.Scenario` objects; :mod:`.scenario` runs one of them
(:func:`~.scenario.run_scenario`, the one function every run goes through); :mod:`.store` is the
output folder (spec hash, rows appended as they complete, resume); :mod:`.runner` distributes
the scenarios with ``dask.distributed``; :mod:`.summary` computes the figures and plots.
"""

"""Tuning the MPC's weights and horizon over a scenario set (issue 12, ``los_mpc_tune``).

ROS-free like the core. :mod:`.spec` parses and validates a tuning spec; :mod:`.evaluate` runs
one parameter set over the scenarios on a ``dask.distributed`` client (one adapter,
:func:`~.evaluate.submit_evaluation`) and reduces the runs to the objectives and constraints;
:mod:`.search` is the Optuna study (ask-and-tell, the paper's weights first); :mod:`.report`
writes the tables, the Pareto figure and the summary.
"""

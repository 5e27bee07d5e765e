"""Thin rclpy nodes: parameters in, messages converted (core/frames.py), the core called,
messages out. One Node subclass per module: vessel_plant, autopilot, mpc_planner (and
mcap_recorder).

BLAS threads: importing this package pins OpenBLAS/OpenMP/MKL to one thread (unless the
variables are already set) before numpy is imported by the core. On a busy core a multi-threaded
BLAS makes the small numpy calls of the control nodes about ten times slower and their timers
drop ticks (see shared/env/ros_on_pypi.md). It only takes effect if numpy is not imported yet,
which holds for the executables (their entry points import this package first).
"""

import os as _os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    _os.environ.setdefault(_var, '1')

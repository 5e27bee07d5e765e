"""Thin rclpy nodes: parameters in, messages converted (core/frames.py), the core called,
messages out. One Node subclass per module: vessel_plant, autopilot, mpc_planner (and
mcap_recorder).

BLAS threads: importing this package pins OpenBLAS/OpenMP/MKL to one thread (unless the
variables are already set) before numpy is imported by the core. On a busy core a multi-threaded
BLAS makes the small numpy calls of the control nodes about ten times slower and their timers
drop ticks (see shared/env/ros_on_pypi.md). It only takes effect if numpy is not imported yet,
which holds for the executables (their entry points import this package first).

Ctrl-C at start-up: in the executables (``sys.argv[0]`` one of the node names) SIGINT is set to
its default action here, so that a SIGINT before ``rclpy.init`` installs rclpy's handler ends
the process quietly instead of with a ``KeyboardInterrupt`` traceback from the middle of an
import; from ``rclpy.init`` on, rclpy's handler shuts the node down cleanly.
"""

import os as _os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    _os.environ.setdefault(_var, '1')

import signal as _signal
import sys as _sys

if _sys.argv and _os.path.basename(_sys.argv[0]) in ('vessel_plant', 'autopilot', 'mpc_planner',
                                                     'mcap_recorder'):
    _signal.signal(_signal.SIGINT, _signal.SIG_DFL)

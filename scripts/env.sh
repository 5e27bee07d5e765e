# Source this file to run the package from the project's own environment, as on a ROS 2 install:
#   . scripts/env.sh            (after scripts/setup.sh)
# It puts the venv and the colcon install on the paths and keeps DDS discovery on this machine
# unless you chose otherwise.
_lmg_here=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
export PATH="$_lmg_here/.venv/bin:$_lmg_here/install/los_mpc_guidance/lib/los_mpc_guidance:$PATH"
export AMENT_PREFIX_PATH="$_lmg_here/install/los_mpc_guidance:$_lmg_here/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PYTHONPATH="$_lmg_here/install/los_mpc_guidance/lib/python3.11/site-packages${PYTHONPATH:+:$PYTHONPATH}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
unset _lmg_here

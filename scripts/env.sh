# Source this file to use the package from the project's own environment, as on a ROS 2 install:
#   . scripts/env.sh            (after scripts/setup.sh)
# It activates the venv (rclpy and the messages come from its ros-jazzy-* wheels), sources the
# colcon install (install/setup.sh, as `. install/setup.bash` would on a real install) and keeps
# DDS discovery on this machine unless you chose otherwise.
_lmg_here=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
export PATH="$_lmg_here/.venv/bin:$PATH"
export AMENT_PREFIX_PATH="$_lmg_here/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# shellcheck disable=SC1091
COLCON_CURRENT_PREFIX="$_lmg_here/install" . "$_lmg_here/install/setup.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
#: where the executables are, for systems without ros2cli (`ros2 run` finds them there);
#: also put on PATH so the tools (los_mpc_paper, los_mpc_bag, ...) can be called by name
export LMG_LIB="$_lmg_here/install/los_mpc_guidance/lib/los_mpc_guidance"
export PATH="$LMG_LIB:$PATH"
unset _lmg_here

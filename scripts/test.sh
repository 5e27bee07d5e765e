#!/usr/bin/env bash
# The README's test command: set up from a fresh clone if needed, then run the whole suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k mpc). Exit code 5 (no tests ran) fails.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$here/scripts/setup.sh"
cd "$here"
set +u  # colcon's install/setup.sh reads unset variables
# shellcheck disable=SC1091
. scripts/env.sh
set -u
export ROS_HOME="${ROS_HOME:-$(mktemp -d -t lmg-ros-home.XXXXXX)}"
set +e
python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "scripts/test.sh: pytest collected no tests: failing" >&2
  exit 1
fi
exit "$rc"

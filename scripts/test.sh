#!/usr/bin/env bash
# The README's test command: set up from a fresh clone if needed, then run the whole suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k mpc). Exit code 5 (no tests ran) fails.
#
#   scripts/test.sh --under-load N [pytest args]
# runs the same suite beside N busy loops (`sh -c 'while :; do :; done'`, each in its own process
# group), the loaded-machine check of the README's "Tests". The loops are killed on every exit
# path: normal end, failure, Ctrl-C (SIGINT), SIGTERM and SIGHUP.
set -euo pipefail
# A shell started in the background by a non-interactive shell (`cmd &` in a script, nohup, CI
# runners) inherits SIGINT ignored, and bash can neither trap nor reset a signal ignored on
# entry: Ctrl-C/`kill -INT` would then do nothing, here and in every child. Re-exec once with
# SIGINT's default disposition (GNU env; without it, go on as before). SIGHUP is left alone
# (nohup ignores it on purpose).
if [ -z "${LMG_SIGNALS_RESET:-}" ] && env --default-signal=INT true 2>/dev/null; then
  LMG_SIGNALS_RESET=1 exec env --default-signal=INT "$BASH" "$0" "$@"
fi
unset LMG_SIGNALS_RESET
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

load=0
case "${1:-}" in
  --under-load)
    [ $# -ge 2 ] || { echo "scripts/test.sh: --under-load needs a number of busy loops" >&2; exit 2; }
    load=$2; shift 2 ;;
  --under-load=*)
    load=${1#--under-load=}; shift ;;
esac
case "$load" in
  ''|*[!0-9]*) echo "scripts/test.sh: --under-load N: N must be a whole number, got '$load'" >&2; exit 2 ;;
esac

"$here/scripts/setup.sh"
cd "$here"
set +u  # colcon's install/setup.sh reads unset variables
# shellcheck disable=SC1091
. scripts/env.sh
set -u
export ROS_HOME="${ROS_HOME:-$(mktemp -d -t lmg-ros-home.XXXXXX)}"

busy_pgids=()
stop_load() {
  local pg
  for pg in "${busy_pgids[@]}"; do
    kill -- -"$pg" 2>/dev/null || true
  done
  for pg in "${busy_pgids[@]}"; do
    wait "$pg" 2>/dev/null || true
  done
  busy_pgids=()
}
trap stop_load EXIT
trap 'stop_load; trap - INT; kill -INT $$' INT
trap 'stop_load; exit 143' TERM
trap 'stop_load; exit 129' HUP
if [ "$load" -gt 0 ]; then
  # The loops run in one session of their own, as if started from another terminal. With the
  # kernel's autogroup scheduling (Linux's default: /proc/sys/kernel/sched_autogroup_enabled),
  # CPU time is shared between sessions first: loops inside the suite's own session would take
  # their share only from pytest's in-process parts (its observers, a fuzzer it runs) and hardly
  # from the nodes, which the tests start in sessions of their own. setsid runs in the
  # background job itself (not a process-group leader, so it does not fork): the session's id,
  # its process group and $! are one pid, which stop_load kills whole.
  setsid sh -c 'for _ in $(seq "$1"); do sh -c "while :; do :; done" & done; wait' sh "$load" &
  busy_pgids+=("$!")
  echo "scripts/test.sh: running beside $load busy loop(s), in session/process group" \
       "${busy_pgids[*]}" >&2
fi

set +e
python -m pytest "$@"
rc=$?
set -e
stop_load
if [ "$rc" -eq 5 ]; then
  echo "scripts/test.sh: pytest collected no tests: failing" >&2
  exit 1
fi
exit "$rc"

#!/usr/bin/env bash
# The README's test command: set up from a fresh clone if needed, then run the whole suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k mpc). Exit code 5 (no tests ran) fails.
#
# The suite runs as two pytest processes at once: the tests marked `dds` (nodes in processes of
# their own over DDS: mostly waiting on messages and simulated time) in the foreground, and the
# others (ROS-free core, in-process nodes, bag files, campaigns: mostly CPU) alongside, in a
# session of their own, their output shown when both have ended. The `dds` tests also marked
# `lockstep` (their stacks' results do not depend on the machine's pace) run in that second
# half, which balances the two halves' wall times; but for those also marked `dds_half` (they
# mostly wait: a node stopped for lockstep.timeout wall s), which run in the first half, for
# the same reason. Each test leases its own ROS domain, so the
# two never meet. The exit code is the first failure's; no test in either half is fine, no test
# at all fails. Each half ends with its 15 slowest tests (pytest --durations).
#
#   scripts/test.sh --serial [pytest args]
# runs one pytest process for the whole suite instead (also chosen when the pytest args select
# by marker, -m).
#
#   scripts/test.sh --benchmarks [pytest args]
# runs only the tests marked `benchmark` (smoke runs of los_mpc_perf, los_mpc_recorder_bench and
# los_mpc_stack_bench, which are commands of their own, not part of the CI suite), in one
# process; the default run leaves them out (-m 'not benchmark'), unless the pytest args select
# by marker themselves.
#
#   scripts/test.sh --under-load N [pytest args]
# runs the same suite beside N busy loops (`sh -c 'while :; do :; done'`, each in its own process
# group), the loaded-machine check of the README's "Tests". The loops (and the other half of the
# suite) are stopped on every exit path: normal end, failure, Ctrl-C (SIGINT), SIGTERM and SIGHUP.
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
serial=0
benchmarks=0
user_m=0
while [ $# -gt 0 ]; do
  case "$1" in
    --under-load)
      [ $# -ge 2 ] || { echo "scripts/test.sh: --under-load needs a number of busy loops" >&2; exit 2; }
      load=$2; shift 2 ;;
    --under-load=*)
      load=${1#--under-load=}; shift ;;
    --serial)
      serial=1; shift ;;
    --benchmarks)
      benchmarks=1; serial=1; shift ;;
    *) break ;;
  esac
done
for a in "$@"; do
  case "$a" in -m|-m*|--markexpr|--markexpr=*) serial=1; user_m=1 ;; esac
done
# the benchmarks' smoke runs: only with --benchmarks (or a -m of the caller's that selects them)
if [ "$benchmarks" -eq 1 ]; then
  marks=(-m benchmark)
elif [ "$user_m" -eq 1 ]; then
  marks=()
else
  marks=(-m 'not benchmark')
fi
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
other_pg=""
tmp_files=()  # the other half's log and the lock: removed on every way out
stop_other() {
  # the other half of the suite, interrupted: SIGINT (pytest tears its fixtures down), then
  # SIGKILL after a bounded wait
  [ -n "$other_pg" ] || return 0
  kill -INT -- -"$other_pg" 2>/dev/null || true
  local _
  for _ in $(seq 60); do
    kill -0 -- -"$other_pg" 2>/dev/null || break
    sleep 0.5
  done
  kill -KILL -- -"$other_pg" 2>/dev/null || true
  wait "$other_pg" 2>/dev/null || true
  other_pg=""
}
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
trap 'stop_other; stop_load; rm -f "${tmp_files[@]}"' EXIT
trap 'stop_other; stop_load; trap - INT; kill -INT $$' INT
trap 'stop_other; stop_load; exit 143' TERM
trap 'stop_other; stop_load; exit 129' HUP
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

if [ "$serial" -eq 1 ]; then
  set +e
  python -m pytest "${marks[@]}" "$@"
  rc=$?
  set -e
  stop_load
  if [ "$rc" -eq 5 ]; then
    echo "scripts/test.sh: pytest collected no tests: failing" >&2
    exit 1
  fi
  exit "$rc"
fi

t0=$(date +%s)
other_log=$(mktemp -t lmg-test-other.XXXXXX)
# the tests marked realtime (free-running stacks whose pace is checked) run last in the dds half
# and wait for this lock, which the other half holds (flock -x) until it ends (test/conftest.py)
LMG_CPU_HALF_LOCK=$(mktemp -t lmg-test-cpu-half.XXXXXX)
export LMG_CPU_HALF_LOCK
tmp_files+=("$other_log" "$LMG_CPU_HALF_LOCK")
# its own session (setsid in the background job does not fork: $! is the session, its process
# group and flock, whose child is the pytest process), without pytest's cache (two pytest
# processes, one cache)
setsid flock -x "$LMG_CPU_HALF_LOCK" python -m pytest -m '(not dds or lockstep) and not dds_half and not benchmark' \
  -p no:cacheprovider --durations=15 "$@" \
  > "$other_log" 2>&1 < /dev/null &
other_pg=$!
for _ in $(seq 100); do  # the lock taken before any dds test can look at it (bounded: 10 s)
  flock -n -s "$LMG_CPU_HALF_LOCK" true 2>/dev/null || break
  sleep 0.1
done
echo "scripts/test.sh: the tests not marked dds, and the lockstep ones but dds_half, run alongside" \
     "(pid $other_pg, output at the end; meanwhile in $other_log)" >&2
set +e
python -m pytest -m 'dds and (not lockstep or dds_half) and not benchmark' --durations=15 "$@"
rc_dds=$?
wait "$other_pg"
rc_other=$?
set -e
other_pg=""
stop_load
echo
echo "================ the tests not marked dds (ran alongside) ================"
cat "$other_log"
echo "scripts/test.sh: dds tests exit $rc_dds, the others exit $rc_other;" \
     "$(( $(date +%s) - t0 )) s of wall time for both" >&2
if [ "$rc_dds" -eq 5 ] && [ "$rc_other" -eq 5 ]; then
  echo "scripts/test.sh: pytest collected no tests: failing" >&2
  exit 1
fi
for rc in "$rc_dds" "$rc_other"; do
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then
    exit "$rc"
  fi
done
exit 0

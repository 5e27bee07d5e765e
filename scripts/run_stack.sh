#!/usr/bin/env bash
# Run the whole guidance stack (the README's main job): vessel_plant, autopilot, mpc_planner and,
# if installed, the MCAP recorder, each its own process, all from config/guidance.yaml.
#
#   scripts/run_stack.sh [--duration SIM_SECONDS] [--rtf FACTOR] [--out DIR] [--no-record]
#                        [--on-timeout stop|free_run] [--route FILE] [--bag DIR]
#                        [--vessel NAME|FILE] [--noise POS_M HEADING_DEG SEED]
#                        [--lockstep-timeout S] [--params FILE]
#
#   --duration S   simulated seconds to run (default 100, the paper's experiment; with --route:
#                  the route's length at the default u_d (0.2 m/s) + 60 s, as los_mpc_paper)
#   (default)      lockstep: simulated time advances only when every node has answered the
#                  current step; a run equals its headless twin and repeats to the byte
#   --rtf F        free-running instead: the plant publishes /clock F times faster than real
#                  time (1 = real time); the planner's deadline then depends on the machine
#   --on-timeout   lockstep: what happens when a node stops answering for lockstep.timeout s:
#                  stop (default: the run is cut, exit 1) or free_run (exit 6, see below)
#   --lockstep-timeout S  lockstep.timeout (wall s, default config/guidance.yaml's 10): how long
#                  a node may answer no step - and the plant publish nothing - before the cut
#   --out DIR      output directory, which must not exist yet (default runs/<UTC timestamp>,
#                  with -2, -3, ... appended when that exists; $LMG_RUNS_DIR instead of runs/):
#                  logs/<node>.log, bag/, report/
#   --no-record    do not start the recorder
#   --bag DIR      the bag directory, which must not exist yet (default OUT/bag)
#   --route FILE   a route file (YAML, e.g. config/routes/survey.yaml: route.waypoints in odom,
#                  switch_distance, end_of_route), given to the nodes after config/guidance.yaml
#   --vessel V     the vessel: a name in config/vessels/ (cybership2, otter) or a path to a
#                  vessel .yaml (docs/vessels.md). Every node and the twin check get
#                  vessel.file (its model, u_d, gains, lookahead bounds, MPC weight), the plant
#                  starts at its u_d. Default: config/guidance.yaml's values (Cybership II)
#   --noise P H S  odometry noise (core/noise.py): position std P m, heading std H degrees,
#                  seed S (an integer); plausibility.jump_tolerance becomes 8 P m if that is more
#                  than config/guidance.yaml's. Seeded: a lockstep run still equals its twin
#   --params FILE  one more parameter file (rcl's YAML), given to every node and to the twin
#                  check after config/guidance.yaml and the run's overlay, so its values win;
#                  e.g. the navigation's noise.* (docs/vessels.md) or odom_rate / control_rate
#
# Start barrier: the plant holds simulated time at 0 until the nodes in wait_for_ready (the
# recorder first) announce on stack/ready that they are ready - the recorder once it has
# matched every publisher of the topics it records. At the end the summary (los_mpc_bag report)
# includes the bag audit: `bag complete`, or `bag INCOMPLETE: <topic> N of M missing (gaps:
# ...)`; an incomplete bag makes this script print that line last and exit 3. A lockstep run is
# then compared with its headless twin (`twin: equal ...`); a difference exits 4.
# One stack per ROS domain: when a node of the stack (vessel_plant, autopilot, mpc_planner,
# mcap_recorder) already runs on $ROS_DOMAIN_ID, it refuses to start (exit 2), naming the domain
# and the nodes found; run the second stack on another ROS_DOMAIN_ID. It watches the graph for
# $LMG_DOMAIN_CHECK_WAIT seconds (default 2.0) before it decides. The check and the start hold
# the domain's lease (flock on $LMG_DOMAIN_LOCK_DIR/<id>.lock, default $TMPDIR/lmg-ros-domains,
# the lock the test suite's domains take: los_mpc_guidance.testing.domains) until the plant's
# start barrier has passed, i.e. the nodes are in the graph: of two starts at once, one runs and
# the other waits, then finds the first one's nodes and exits 2. (LMG_DOMAIN_LEASED=<id>: the
# caller holds that lease for its children, which then exclude each other on <id>.start.lock.)
#
# Run end: no wall-clock bound. A lockstep run goes on as long as its nodes answer; the only
# stop is the plant's watchdog (no step answered for lockstep.timeout wall s, naming the node).
# A free-running run ends when the plant has simulated --duration. Every early end (the
# watchdog, a node's exit, a signal, a full disk) prints one line last, e.g.
#   run cut at t = 58.0 of 70.0 s: autopilot answered no step for 10.0 s (...)
# and the summary says `simulated T of D s` (read from the plant's end line). Exit codes:
#   0  simulated --duration, bag complete, (lockstep) equal to its headless twin
#   1  run cut: the lockstep watchdog, the autopilot's watch on a stopped or hung plant (no
#      step and no status for lockstep.timeout s), a node exited or failed, the plant ended short
#   2  refused to start: bad option, --out/--bag exists, another stack on the domain, or (the
#      plant's start barrier) a recorded run whose recorder is not ready, the barrier making
#      no progress for wait_timeout s: `run refused: mcap_recorder not ready, ...` printed last
#   3  bag INCOMPLETE (the audit's line is printed last)
#   4  the lockstep run differs from its headless twin
#   5  the bag cannot be written (`disk full at t = ...`, or unwritable): the recorder exits
#      and the run is cut
#   6  --on-timeout free_run took effect: the run reached --duration free-running from
#      `lockstep left at t = ...` (printed last); no twin check
#   130 interrupted (SIGINT/SIGTERM); the run-cut line says where
#
# Uses `ros2 run los_mpc_guidance <node>` when ros2 is on PATH (a real ROS 2 Jazzy install with
# this package built and sourced), otherwise the same executables from the project's colcon
# install ($LMG_LIB, after scripts/setup.sh and scripts/env.sh, which this script runs itself).
# DDS discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless you set
# it. Stops when the plant has simulated the given time (it then exits by itself) or on Ctrl-C;
# the children are stopped by PID, one after the other in reverse start order (the recorder,
# started first, last): SIGINT (and SIGCONT, for a stopped one), SIGTERM after 5 s, SIGKILL
# after 3 s more.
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
duration=100
duration_given=0
rtf=""
out=""
record=1
on_timeout=stop
route_file=""
bag_dir=""
vessel=""
noise=""
ls_timeout=""
params_file=""
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration="${2:-}"; duration_given=1; shift 2 ;;
    --rtf) rtf="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --no-record) record=0; shift ;;
    --on-timeout) on_timeout="$2"; shift 2 ;;
    --route) route_file="${2:-}"; shift 2 ;;
    --bag) bag_dir="${2:-}"; shift 2 ;;
    --noise) noise="${2:-} ${3:-} ${4:-}"; shift $(( $# < 4 ? $# : 4 )) ;;
    --vessel) vessel="${2:-}"; [ -n "$vessel" ] || { echo "run_stack.sh: --vessel needs a name or a file" >&2; exit 2; }; shift 2 ;;
    --lockstep-timeout) ls_timeout="${2:-}"; shift 2 ;;
    --params) params_file="${2:-}"; shift $(( $# < 2 ? $# : 2 )) ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 0 ;;
    *) echo "run_stack.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
is_number() { [[ "$1" =~ ^[0-9]+([.][0-9]+)?$ ]]; }
is_number "$duration" || { echo "run_stack.sh: --duration must be a positive number" >&2; exit 2; }
lockstep=1
[ -n "$rtf" ] && lockstep=0
[ -z "$rtf" ] && rtf=1
is_number "$rtf" || { echo "run_stack.sh: --rtf must be a positive number" >&2; exit 2; }
awk "BEGIN{exit !($rtf > 0 && $duration > 0)}" || { echo "run_stack.sh: --rtf and --duration must be > 0" >&2; exit 2; }
if [ -n "$route_file" ]; then
  [ -f "$route_file" ] && [ -r "$route_file" ] || {
    echo "run_stack.sh: --route $route_file: no such (readable) file" >&2; exit 2; }
  route_file=$(cd "$(dirname "$route_file")" && pwd)/$(basename "$route_file")
fi
if [ -n "$params_file" ]; then
  [ -f "$params_file" ] && [ -r "$params_file" ] || {
    echo "run_stack.sh: --params $params_file: no such (readable) file" >&2; exit 2; }
  params_file=$(cd "$(dirname "$params_file")" && pwd)/$(basename "$params_file")
fi
noise_pos=""; noise_rad=""; noise_seed=""; noise_jump=""
if [ -n "$noise" ]; then
  read -r noise_pos noise_deg noise_seed <<<"$noise"
  { is_number "${noise_pos:-x}" && is_number "${noise_deg:-x}" && [[ "${noise_seed:-x}" =~ ^[0-9]+$ ]]; } || {
    echo "run_stack.sh: --noise needs three numbers: POS_M (>= 0) HEADING_DEG (>= 0) SEED (an integer >= 0)" >&2; exit 2; }
  noise_pos=$(awk "BEGIN{printf \"%.17g\", $noise_pos}")
  noise_rad=$(awk "BEGIN{printf \"%.17g\", $noise_deg * atan2(0, -1) / 180}")
  noise_jump=$(awk "BEGIN{j = 8 * $noise_pos; if (j > 1.0) printf \"%.17g\", j}")
  [[ "$noise_pos" == *.* || "$noise_pos" == *e* ]] || noise_pos="$noise_pos.0"
  [[ "$noise_rad" == *.* || "$noise_rad" == *e* ]] || noise_rad="$noise_rad.0"
  [ -z "$noise_jump" ] || [[ "$noise_jump" == *.* || "$noise_jump" == *e* ]] || noise_jump="$noise_jump.0"
fi
if [ -n "$ls_timeout" ]; then
  is_number "$ls_timeout" && awk "BEGIN{exit !($ls_timeout > 0)}" || {
    echo "run_stack.sh: --lockstep-timeout must be a number > 0 (wall s)" >&2; exit 2; }
fi
case "$on_timeout" in stop|free_run) ;; *) echo "run_stack.sh: --on-timeout must be stop or free_run" >&2; exit 2 ;; esac
# floats for ROS parameters ("10" would be an integer parameter)
rtf_f=$(awk "BEGIN{printf \"%.6f\", $rtf}")

# Ctrl-C / SIGTERM at any moment, set-up included: the traps come before the first step
pids=()
names=()
alive() { kill -0 -- "$1" 2>/dev/null; }  # a pid, or -pgid: any of the group
stop_pid() {  # SIGINT, then SIGTERM after 5 s, then SIGKILL after 3 s more
  # each child leads its own process group (setsid): signal the group, so that with
  # `ros2 run` both the launcher and the node it runs get the signal
  local pid=$1 name=$2 i
  alive "$pid" || return 0
  kill -INT -- "-$pid" 2>/dev/null || kill -INT "$pid" 2>/dev/null || true
  kill -CONT -- "-$pid" 2>/dev/null || true  # a stopped (SIGSTOP) node acts on it then
  for ((i = 0; i < 50; i++)); do alive "$pid" || return 0; sleep 0.1; done
  echo "[run_stack] $name did not stop on SIGINT: SIGTERM" >&2
  kill -TERM -- "-$pid" 2>/dev/null || kill -TERM "$pid" 2>/dev/null || true
  for ((i = 0; i < 30; i++)); do alive "$pid" || return 0; sleep 0.1; done
  echo "[run_stack] $name did not stop on SIGTERM: SIGKILL" >&2
  kill -KILL -- "-$pid" 2>/dev/null || kill -KILL "$pid" 2>/dev/null || true
}
stopped=0
stop_all() {
  [ "$stopped" = 1 ] && return 0
  stopped=1
  local i
  # reverse start order: the recorder (started first) stops last
  for ((i=${#pids[@]}-1; i>=0; i--)); do stop_pid "${pids[$i]}" "${names[$i]}"; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
}
interrupted=0
status=0
setup_tmp=""
on_signal() {  # leave the set-up step or the wait loop; then stop, report and say where it went
  interrupted=1
}
trap on_signal INT TERM
trap 'stop_all; [ -n "$setup_tmp" ] && rm -f "$setup_tmp"' EXIT
setup_step() {  # setup_step KILL_SIGNAL CMD...: a set-up command, its own process group, that a
  # Ctrl-C/SIGTERM of this script stops at once (KILL_SIGNAL to its group, SIGKILL after 3 s),
  # the script then exits 130 with nothing started; else returns the command's exit code
  local sig=$1 n=0 rc=0; shift
  setsid "$@" &
  setup_child=$!
  # (the whole group: colcon under setup.sh may outlive its parent for a moment)
  while alive "$setup_child" || { [ "$interrupted" = 1 ] && alive "-$setup_child"; }; do
    if [ "$interrupted" = 1 ]; then
      [ "$n" = 0 ] && kill "-$sig" -- "-$setup_child" 2>/dev/null
      [ "$n" = 30 ] && kill -KILL -- "-$setup_child" 2>/dev/null
      n=$((n + 1))
    fi
    sleep 0.1
  done
  wait "$setup_child" || rc=$?
  setup_child=""
  if [ "$interrupted" = 1 ]; then
    echo "[run_stack] interrupted during set-up: nothing was started" >&2
    exit 130
  fi
  return "$rc"
}

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
if command -v ros2 >/dev/null 2>&1 && ros2 pkg prefix los_mpc_guidance >/dev/null 2>&1; then
  launcher=(ros2 run los_mpc_guidance)
  config="$(ros2 pkg prefix los_mpc_guidance)/share/los_mpc_guidance/config/guidance.yaml"
  [ -f "$config" ] || config="$here/config/guidance.yaml"
  bag_tool=$(command -v los_mpc_bag || true)
else
  setup_step TERM "$here/scripts/setup.sh"
  set +u  # install/setup.sh reads unset variables
  # shellcheck disable=SC1091
  . "$here/scripts/env.sh"
  set -u
  launcher=()
  config="$here/config/guidance.yaml"
  bag_tool=""
  [ -x "$LMG_LIB/los_mpc_bag" ] && bag_tool="$LMG_LIB/los_mpc_bag"
  [ -z "$bag_tool" ] && bag_tool=$(command -v los_mpc_bag || true)
fi
exe() {  # exe NODE: sets node_cmd to the command line that runs NODE (an array, and no
  # $(...): see the wait loop below on traps that land in a command substitution)
  if [ ${#launcher[@]} -gt 0 ]; then node_cmd=("${launcher[@]}" "$1")
  else node_cmd=("$LMG_LIB/$1"); fi
}
have_exe() {
  # (awk reads all of ros2's output: grep -q would close the pipe early, and pipefail fail)
  if [ ${#launcher[@]} -gt 0 ]; then
    ros2 pkg executables los_mpc_guidance 2>/dev/null | awk -v e="$1" '$2 == e {f = 1} END {exit !f}'
  else [ -x "$LMG_LIB/$1" ]; fi
}

# one stack per domain: its node names must not be on the graph already
stack_nodes=(vessel_plant autopilot mpc_planner mcap_recorder)
domain="${ROS_DOMAIN_ID:-0}"
# ... checked and started under the domain's lease (see the header), so that two starts at once
# cannot both pass the check; held until the plant's start barrier has passed (release_lease)
lock_dir="${LMG_DOMAIN_LOCK_DIR:-${TMPDIR:-/tmp}/lmg-ros-domains}"
lock_file="$lock_dir/$domain.lock"
[ "${LMG_DOMAIN_LEASED:-}" = "$domain" ] && lock_file="$lock_dir/$domain.start.lock"
lease_held=0
if command -v flock >/dev/null 2>&1 && mkdir -p "$lock_dir" 2>/dev/null \
    && exec {lock_fd}>>"$lock_file"; then
  chmod 1777 "$lock_dir" 2>/dev/null || true
  noted=0
  until flock -w 1 "$lock_fd"; do  # (1-s waits: a Ctrl-C is acted on within a second)
    if [ "$interrupted" = 1 ]; then
      echo "[run_stack] interrupted while waiting for the lease of ROS_DOMAIN_ID=$domain: nothing was started" >&2
      exit 130
    fi
    if [ "$noted" = 0 ]; then
      noted=1
      echo "[run_stack] ROS_DOMAIN_ID=$domain is held by another start or test ($lock_file:" \
           "$(head -c 200 "$lock_file" | tr '\n' ' ')): waiting for it" >&2
    fi
  done
  [ "$interrupted" = 1 ] && { echo "[run_stack] interrupted during set-up: nothing was started" >&2; exit 130; }
  lease_held=1
  # a start that held the lease before this one and has its stack running now left a marker
  # "<pid> scripts/run_stack.sh running <plant pid> <nodes>" (release_lease): refused at once,
  # however slow discovery is on a loaded machine (the graph check below needs its nodes seen)
  holder=""; holder_state=""; holder_plant=""; holder_nodes=""
  read -r holder _ holder_state holder_plant holder_nodes <"$lock_file" 2>/dev/null || true
  if [ "$holder_state" = running ] && [ "$holder" != "$$" ] && kill -0 "$holder_plant" 2>/dev/null; then
    echo "run_stack.sh: ROS_DOMAIN_ID=$domain already has nodes of a stack: ${holder_nodes//,/ } (run_stack.sh pid $holder)." \
         "One stack per domain: stop that one, or start this one with another ROS_DOMAIN_ID." >&2
    exit 2
  fi
  echo "$$ scripts/run_stack.sh starting" >"$lock_file" 2>/dev/null || true
else
  lock_fd=""
  echo "[run_stack] warning: cannot take the lease of ROS_DOMAIN_ID=$domain ($lock_file; no flock?):" \
       "the one-stack check is not race-free" >&2
fi
release_lease() {
  [ "$lease_held" = 1 ] || return 0
  lease_held=0
  # the marker a start waiting for the lease reads (above): this stack runs while its plant does
  if [ -n "${plant_pid:-}" ] && kill -0 "$plant_pid" 2>/dev/null; then
    echo "$$ scripts/run_stack.sh running $plant_pid $started_nodes" >"$lock_file" 2>/dev/null || true
  fi
  flock -u "$lock_fd" 2>/dev/null || true
  exec {lock_fd}>&-
}
py=python3
command -v "$py" >/dev/null 2>&1 || py=python
setup_tmp=$(mktemp -t lmg-domain-check.XXXXXX)
# (a read-only probe: on Ctrl-C it is killed outright)
check=0
setup_step KILL "$py" -m los_mpc_guidance.tools.domain_check \
  --wait "${LMG_DOMAIN_CHECK_WAIT:-2.0}" "${stack_nodes[@]}" >"$setup_tmp" || check=$?
found=$(cat "$setup_tmp")
if [ "$check" = 1 ]; then
  echo "run_stack.sh: ROS_DOMAIN_ID=$domain already has nodes of a stack: $(echo "$found" | paste -sd ' ' -)." \
       "One stack per domain: stop that one, or start this one with another ROS_DOMAIN_ID." >&2
  exit 2
elif [ "$check" != 0 ]; then
  echo "[run_stack] warning: could not check ROS_DOMAIN_ID=$domain for a running stack (exit $check): starting anyway" >&2
fi

# --vessel: the file, validated (Theorem 1's bound from its model, ...); its path and u_d
vessel_file=""
vessel_u_d=""
if [ -n "$vessel" ]; then
  rc=0
  setup_step KILL "$py" -c '
import sys
from los_mpc_guidance.core.vessels import load_vessel
from los_mpc_guidance.errors import ParameterError
try:
    spec = load_vessel(sys.argv[1])
except ParameterError as err:
    sys.exit(f"run_stack.sh: --vessel: {err}")
print(spec.path.resolve(), repr(spec.u_d))
' "$vessel" >"$setup_tmp" || rc=$?
  [ "$rc" = 0 ] || exit 2
  read -r vessel_file vessel_u_d <"$setup_tmp"
fi

# --route without --duration: the whole route (its length at u_d + 60 s, the rule
# of los_mpc_paper --route), not the paper's 100 s
if [ -n "$route_file" ] && [ "$duration_given" = 0 ]; then
  rc=0
  setup_step KILL "$py" -c '
import sys
from los_mpc_guidance.core.guidance import GuidanceParams
from los_mpc_guidance.core.route import load_route
from los_mpc_guidance.errors import GuidanceError
try:
    route = load_route(sys.argv[1])
except GuidanceError as err:
    sys.exit(f"run_stack.sh: --route: {err}")
u_d = float(sys.argv[2]) if sys.argv[2] else GuidanceParams().u_d
print(round(sum(route.lengths) / u_d + 60.0))
' "$route_file" "$vessel_u_d" >"$setup_tmp" || rc=$?
  [ "$rc" = 0 ] || exit 2
  duration=$(cat "$setup_tmp")
  echo "[run_stack] --route without --duration: the whole route, ${duration} s of simulated time"
fi

# every run its own output folder, never an existing one (mkdir without -p is the test)
if [ -n "$out" ]; then
  if ! mkdir -- "$out" 2>/dev/null; then
    echo "run_stack.sh: --out $out exists (or cannot be created): every run gets its own output folder" >&2
    exit 2
  fi
else
  runs="${LMG_RUNS_DIR:-$here/runs}"
  mkdir -p "$runs"
  base="$runs/$(date -u +%Y%m%dT%H%M%SZ)"
  out=$base
  n=1
  until mkdir -- "$out" 2>/dev/null; do
    n=$((n + 1))
    out="$base-$n"
    [ "$n" -gt 1000 ] && { echo "run_stack.sh: cannot create an output folder under $runs" >&2; exit 2; }
  done
fi
mkdir -p "$out/logs"
out=$(cd "$out" && pwd)
if [ -z "$bag_dir" ]; then
  bag_dir="$out/bag"
elif [ -e "$bag_dir" ] || [ -L "$bag_dir" ]; then
  echo "run_stack.sh: --bag $bag_dir exists: every run gets its own bag" >&2
  rmdir "$out/logs" "$out" 2>/dev/null || true
  exit 2
elif [ ! -d "$(dirname "$bag_dir")" ]; then
  echo "run_stack.sh: --bag $bag_dir: its folder $(dirname "$bag_dir") does not exist" >&2
  rmdir "$out/logs" "$out" 2>/dev/null || true
  exit 2
else
  bag_dir=$(cd "$(dirname "$bag_dir")" && pwd)/$(basename "$bag_dir")
fi
export ROS_LOG_DIR="${ROS_LOG_DIR:-$out/logs/ros}"

# the plant is the clock (also at --rtf 1, so that every node starts from the same t = 0); it
# holds simulated time until autopilot, planner (and recorder) subscribe to odom, and exits
# after --duration.
# These go in an overlay parameter file given after config/guidance.yaml: with rcl, a value from
# a --params-file wins over the same parameter given with -p.
sim_args=(-p use_sim_time:=true)
wait_nodes="autopilot,mpc_planner"
have_recorder=0
if [ "$record" = 1 ] && have_exe mcap_recorder; then have_recorder=1; fi
[ "$have_recorder" = 1 ] && wait_nodes="mcap_recorder,$wait_nodes"
overlay="$out/run_params.yaml"
{
  echo "# written by scripts/run_stack.sh, applied on top of $config"
  echo "/**:"
  echo "  ros__parameters:"
  echo "    trusted:  # who may command (README, \"Security\"): other publishers are dropped"
  echo "      planner: mpc_planner"
  echo "      autopilot: autopilot"
  echo "      plant: vessel_plant"
  if [ -n "$vessel_file" ]; then
    echo "    vessel:   # --vessel: its values replace the vessel.*, guidance.*, ... above"
    echo "      file: \"$vessel_file\""
  fi
  if [ -n "$noise_jump" ]; then
    echo "    plausibility:  # --noise: two fixes differ by the noise of both (core/noise.py)"
    echo "      jump_tolerance: $noise_jump"
  fi
  if [ "$lockstep" = 1 ]; then
    echo "    lockstep:"
    echo "      enabled: true"
    echo "      on_timeout: $on_timeout"
    [ -n "$ls_timeout" ] && echo "      timeout: $(awk "BEGIN{printf \"%.6f\", $ls_timeout}")"
  fi
  echo "vessel_plant:"
  echo "  ros__parameters:"
  echo "    publish_clock: true"
  echo "    real_time_factor: $rtf_f"
  echo "    wait_for_ready: \"$wait_nodes\""
  echo "    duration: $(awk "BEGIN{printf \"%.6f\", $duration}")"
  if [ -n "$vessel_u_d" ]; then
    echo "    initial:"
    echo "      u: $vessel_u_d  # the vessel's u_d"
  fi
  if [ -n "$noise_pos" ]; then
    echo "    noise:  # --noise"
    echo "      position_std: $noise_pos"
    echo "      heading_std: $noise_rad"
    echo "      seed: $noise_seed"
  fi
} >"$overlay"
route_args=()
[ -n "$route_file" ] && route_args=(--params-file "$route_file")
plant_args=(${route_args[@]+"${route_args[@]}"} --params-file "$overlay")
sim_args+=(${route_args[@]+"${route_args[@]}"} --params-file "$overlay")
if [ -n "$params_file" ]; then
  plant_args+=(--params-file "$params_file")
  sim_args+=(--params-file "$params_file")
fi


if [ "$lockstep" = 1 ]; then
  running="in lockstep (every node answers every step; no wall-clock bound: the plant stops a run no node answers for lockstep.timeout s)"
else
  wall=$(awk "BEGIN{printf \"%.1f\", $duration / $rtf}")
  running="free-running at x${rtf} (about ${wall} s of wall time)"
fi
d_fmt=$(awk "BEGIN{printf \"%.3f\", $duration}" | sed -e 's/0*$//' -e 's/\.$/.0/')

# No command substitution from the first node's start to the end of the wait loop, nor in
# stop_pid: bash 5.2 runs a trap that lands while it parses a $(...) with the parser's state and
# then fails ("interrupt trap: line 2: unexpected EOF while looking for matching `)'", exit 2
# with the nodes left to the EXIT trap), or the $(...) expands to nothing. The loop reads bash's
# own clock ($SECONDS) instead of $(date +%s). (test_run_stack_signals.py found it.)
start() {  # start NAME ARGS...: one node, its own process group, log in $out/logs/NAME.log
  local name=$1 node_cmd; shift
  exe "$name"
  if [ "$lease_held" = 1 ]; then  # (the nodes must not hold the domain's lease)
    setsid "${node_cmd[@]}" --ros-args --params-file "$config" "$@" >"$out/logs/$name.log" 2>&1 {lock_fd}>&- &
  else
    setsid "${node_cmd[@]}" --ros-args --params-file "$config" "$@" >"$out/logs/$name.log" 2>&1 &
  fi
  pids+=("$!")
  names+=("$name")
  started_nodes+="/$name,"
  echo "[run_stack] started $name (pid $!)"
}
recording=0
audit_line=""
started_nodes=""  # "/a,/b,": the lease's marker (release_lease)
if [ "$have_recorder" = 1 ]; then
  start mcap_recorder "${sim_args[@]}" -p "output_dir:=$bag_dir"
  recording=1
elif [ "$record" = 1 ]; then
  echo "[run_stack] no mcap_recorder executable: not recording"
fi
start vessel_plant "${plant_args[@]}"
start autopilot "${sim_args[@]}"
start mpc_planner "${sim_args[@]}"

# run until the plant has simulated --duration seconds (it exits then), a node exits early, or
# Ctrl-C; no wall-clock bound (see the header)
echo "[run_stack] running ${duration} s of simulated time $running; Ctrl-C stops"
plant_pid=${pids[$((${#pids[@]}-3))]}
plant_log="$out/logs/vessel_plant.log"
plant_rc=""
early=""       # the node that exited before the plant, and its code
early_rc=""
while :; do
  if [ "$interrupted" = 1 ]; then
    echo "[run_stack] interrupted: stopping the nodes"
    break
  fi
  # the start barrier has passed: every node is in the graph, a second start now sees them
  if [ "$lease_held" = 1 ] && grep -q 'simulated time starts' "$plant_log" 2>/dev/null; then
    release_lease
  fi
  if ! alive "$plant_pid"; then
    wait "$plant_pid" && plant_rc=0 || plant_rc=$?
    break
  fi
  for i in "${!pids[@]}"; do
    if [ -z "$early" ] && [ "${pids[$i]}" != "$plant_pid" ] && ! alive "${pids[$i]}"; then
      early=${names[$i]}
      wait "${pids[$i]}" && early_rc=0 || early_rc=$?
    fi
  done
  if [ -n "$early" ]; then
    echo "[run_stack] $early exited early (exit $early_rc); see $out/logs/$early.log" >&2
    break
  fi
  sleep 0.2
done
release_lease
stop_all
[ -z "$plant_rc" ] && { wait "$plant_pid" 2>/dev/null && plant_rc=0 || plant_rc=$?; }

# how the run ended: the simulated time from the plant's end line, the reason from whoever ended it
span=$("$py" -m los_mpc_guidance.runend span "$plant_log" 2>/dev/null) || span=""
reached=0
[ -n "$span" ] && awk "BEGIN{exit !($span >= $duration - 1e-6)}" && reached=1
cut=""            # the run-cut line (empty: the run simulated --duration)
refused=""        # the plant's start barrier refused the run (run refused: ...)
left=""           # lockstep gave way to free-running (--on-timeout free_run)
cut_at() { cut="run cut at t = ${span:-?} of $d_fmt s: $1"; }
if [ -n "$early" ]; then
  if [ "$early" = mcap_recorder ] && [ "$early_rc" = 5 ]; then
    why=$(grep -m1 -o -E '(disk full|bag unwritable) at t = .*' "$out/logs/mcap_recorder.log" 2>/dev/null | sed 's/: ending the run$//') \
      || why="the bag cannot be written (mcap_recorder exit 5; its log is incomplete: $bag_dir full?)"
    cut_at "$why"
    status=5
  elif why=$("$py" -m los_mpc_guidance.runend reason "$out/logs/$early.log" 2>/dev/null); then
    # the node cut the run itself (the autopilot's watch on a stopped or hung plant): its
    # reason; the span from the plant's end line (a plant continued by the stop writes one),
    # else the last step that node saw
    [ -n "$span" ] || span=$("$py" -m los_mpc_guidance.runend span "$out/logs/$early.log" 2>/dev/null) || span=""
    cut_at "$why"
    status=1
  else
    cut_at "$early exited (exit $early_rc) before the plant had simulated the run; see $out/logs/$early.log"
    status=1
  fi
elif [ "$interrupted" = 1 ]; then
  cut_at "interrupted (SIGINT/SIGTERM to run_stack.sh)"
elif [ "$plant_rc" = 2 ] && refused=$("$py" -m los_mpc_guidance.runend refused "$plant_log" 2>/dev/null); then
  status=2  # the start barrier refused the run: nothing was simulated, nothing to report
elif [ "$plant_rc" != 0 ]; then
  cut=$("$py" -m los_mpc_guidance.runend cut "$plant_log" 2>/dev/null) \
    || cut_at "vessel_plant failed (exit $plant_rc); see $plant_log"
  status=1
elif [ "$reached" = 0 ]; then
  cut_at "vessel_plant exited before its duration; see $plant_log"
  status=1
else
  left=$("$py" -m los_mpc_guidance.runend left "$plant_log" 2>/dev/null) || left=""
fi
echo "[run_stack] logs: $out/logs"
if [ "$recording" = 1 ] && [ -z "$refused" ]; then
  echo "[run_stack] bag: $bag_dir"
  if [ -n "$bag_tool" ]; then
    # the report, the audit and (a lockstep run that ended as asked) the twin check: one process,
    # one read of the bag; a lockstep run equals its headless twin (every odometry's y, every
    # tick's mu); an incomplete bag (exit 3) is not compared
    twin_args=()
    if [ "$lockstep" = 1 ] && [ -z "$cut" ] && [ -z "$left" ] && [ "$status" = 0 ]; then
      twin_args=(--twin --params-file "$config" ${route_args[@]+"${route_args[@]}"} --params-file "$overlay")
      [ -n "$params_file" ] && twin_args+=(--params-file "$params_file")
    fi
    set +e
    "$bag_tool" report "$bag_dir" --out "$out/report" ${twin_args[@]+"${twin_args[@]}"} 2>&1 | tee "$out/report.txt"
    report_rc=${PIPESTATUS[0]}
    set -e
    echo "[run_stack] report: $out/report"
    if [ "$report_rc" = 3 ]; then
      # the audit: the nodes' publish counters name messages the bag lacks
      audit_line=$(grep -m1 -o 'bag INCOMPLETE: .*' "$out/report.txt" || echo 'bag INCOMPLETE')
      [ "$status" = 0 ] && status=3
    elif [ "$report_rc" != 0 ] && [ "$report_rc" != 4 ]; then
      echo "[run_stack] bag report failed (exit $report_rc)" >&2
    fi
    if [ ${#twin_args[@]} -gt 0 ] && [ "$report_rc" != 0 ] && [ "$report_rc" != 3 ]; then
      twin_rc=$report_rc
      if [ "$report_rc" != 4 ]; then
        # the report failed before its twin check (a damaged bag, an unwritable plot): on its own
        set +e
        "$bag_tool" twin "$bag_dir" "${twin_args[@]:1}"
        twin_rc=$?
        set -e
      fi
      if [ "$twin_rc" != 0 ]; then
        echo "[run_stack] the run differs from its headless twin (los_mpc_bag twin, exit $twin_rc)" >&2
        status=4
      fi
    fi
  fi
fi
echo "[run_stack] output: $out"
if [ -n "$span" ]; then echo "[run_stack] simulated $span of $d_fmt s"
else echo "[run_stack] simulated ? of $d_fmt s (the plant wrote no end line)"; fi
# the last line: why the run was cut, else the audit's verdict on an incomplete bag, else that
# lockstep gave way to free-running
if [ -n "$refused" ]; then
  echo "[run_stack] $refused (refused to start: exit 2)" >&2
elif [ -n "$cut" ]; then
  echo "[run_stack] $cut" >&2
elif [ -n "$audit_line" ]; then
  echo "[run_stack] $audit_line" >&2
elif [ -n "$left" ]; then
  echo "[run_stack] $left (--on-timeout free_run: no twin check)" >&2
  [ "$status" = 0 ] && status=6
fi
[ "$interrupted" = 1 ] && exit 130
exit "$status"

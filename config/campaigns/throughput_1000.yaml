# Issue 12's throughput goal: a 1000-scenario campaign of 100-s MPC runs (the paper's
# experiment from y(0) in [-10, 10] m, 200 Hz, MPC at 1 Hz), on this machine's 2 cores:
#   los_mpc_campaign config/campaigns/throughput_1000.yaml --out runs/tp1000 --workers 2
# (the summary's "This invocation" line gives the wall time and runs/s; use a new --out for
# each measurement: a finished folder skips everything)
name: throughput_1000
seed: 11
engine: compiled
base:
  sim: {duration: 100.0}
fixed:
  delta_mode: mpc
random:
  n: 1000
  factors:
    y0: {uniform: [-10.0, 10.0]}

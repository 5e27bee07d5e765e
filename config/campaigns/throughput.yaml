# Throughput of the campaign runner: 24 runs of the paper's experiment (100 s, MPC, y(0) in
# [-10, 10] m), for runs/s against the number of workers:
#   los_mpc_campaign config/campaigns/throughput.yaml --out runs/tp_w1 --workers 1
#   los_mpc_campaign config/campaigns/throughput.yaml --out runs/tp_w2 --workers 2
#   los_mpc_campaign config/campaigns/throughput.yaml --out runs/tp --overhead 2000
name: throughput
seed: 7
engine: compiled
base:
  sim: {duration: 100.0}
fixed:
  delta_mode: mpc
random:
  n: 24
  factors:
    y0: {uniform: [-10.0, 10.0]}

# los_mpc_tune spec: search the MPC's weights of (23) and its horizon over five starts.
#   los_mpc_tune config/tuning/default.yaml --out runs/tune
# Each run is the paper's MPC experiment (Section 5: 200-Hz control, T_s = 1 s, Theorem 1's
# constants) from the scenario's initial state; only K_y, K_Delta, K_mu and H_p change.
duration: 120.0          # s per run (the far start settles after about 70 s)
engine: compiled         # compiled | reference
native: false            # compiled engine: CasADi's virtual machine for the MPC (no C compile
                         # per weight set; the same numbers)
scenarios:               # path frame: y0 cross-track (m), psi_rel0 = psi - chi_p (rad)
  - {name: paper, y0: 4.0}                      # the paper's start, Delta(0) = 6 m
  - {name: towards, y0: 4.0, psi_rel0: -0.5}    # already heading towards the path
  - {name: port_away, y0: -2.0, psi_rel0: -0.5} # the other side, heading away
  - {name: near_away, y0: 1.0, psi_rel0: 0.5}   # close, heading away
  - {name: far, y0: 8.0}                        # twice the paper's offset
search:                  # weights log-uniform, H_p integer; each range holds the paper's value
  k_y: {low: 0.006, high: 0.6}           # paper 0.06
  k_delta: {low: 5.0e-9, high: 5.0e-5}   # paper 5e-7
  k_mu: {low: 1.0e-7, high: 1.0e-3}      # paper 1e-5
  horizon: {low: 6, high: 20}            # paper 13
objective:
  overshoot_max_m: 0.05  # the pick: lowest mean settle time with overshoot <= 0.05 m (the band)
study:
  sampler: tpe           # tpe (multivariate, constant liar) | nsga2 (80 trials: TPE found a denser
                         # front near the paper's weights than NSGA-II's 5 generations of 16)
  trials: 80             # the paper's trial included
  seed: 2009
  population: 16         # nsga2 only
  in_flight: 2

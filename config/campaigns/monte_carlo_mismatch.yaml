# Issue 12 part 3, repeated with +-20 % plant-vs-model mismatch on damping and mass: the plant's
# M and D entries are the nominal ones times a factor drawn in [0.8, 1.2] per group (all of M
# by one factor, all of D by another); the autopilot and the MPC keep the nominal model.
#   los_mpc_campaign config/campaigns/monte_carlo_mismatch.yaml --out runs/mc_mismatch
# 10,000 random initial conditions, each run with the MPC's Delta(t) and with a constant
# Delta = Delta(0) (the same initial condition: scenarios 2k and 2k+1), 400 s each (the
# slowest corner, |y(0)| = 50 m heading away from the path, settles after about 330 s).
#  - y(0): cross-track error up to 50 m on either side
#  - psi(0) - chi_p: any heading, uniform on [-pi, pi)
#  - u(0): 0 to 2 u_d = 0.4 m/s
#  - v(0), r(0): within what the vessel reaches under its autopilot: the peaks of |v| and |r|
#    over closed-loop runs from the corners of this box (|y| = 50, psi = +-3.1, u = 0 / 0.4,
#    Delta = 3.2 / 10) are 0.247 m/s and 3.28 rad/s (the yaw moment saturates at
#    max_thrust_r = 20 N m); the box is |v| <= 0.25 m/s, |r| <= 3.0 rad/s
#  - Delta(0) in [Delta1, Delta2] = [3.2, 10] m (the constant value in constant mode)
# The paper's discretisation of the plant and the autopilot (Euler, 0.005 s, 200 Hz).
name: monte_carlo_mismatch
seed: 2009
engine: compiled
base:
  sim: {duration: 400.0, dt: 0.005}
grid:
  delta_mode: [mpc, constant]
random:
  n: 10000
  factors:
    y0: {uniform: [-50.0, 50.0]}
    psi0: {uniform: [-3.141592653589793, 3.141592653589793]}
    u0: {uniform: [0.0, 0.4]}
    v0: {uniform: [-0.25, 0.25]}
    r0: {uniform: [-3.0, 3.0]}
    delta0: {uniform: [3.2, 10.0]}
    mismatch.mass: {uniform: [0.8, 1.2]}
    mismatch.damping: {uniform: [0.8, 1.2]}
traces: {count: 200, every_s: 1.0}

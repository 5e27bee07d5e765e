# Cybership II (NTNU's 1:70 model of a supply ship, L = 1.255 m): the package's default vessel,
# the paper's (Pavlov, Nordahl & Breivik 2009, Section 5). Loaded by
# los_mpc_guidance.core.vessels.load_vessel('cybership2'); docs/vessels.md describes the format.
#
# Every number is {value, unit, source}. `model` holds the coefficients of the 3-DOF model (2)
# in the ORIGINAL body frame (core/model.py VesselParams; the body-frame shift is derived from
# them); `guidance` the desired speed and the autopilot gains of (4)-(5); `stability` Theorem 1's
# Delta1 < Delta2 and the starting lookahead; `mpc` the convergence weight of the cost (23).
# These are exactly today's defaults of VesselParams, GuidanceParams, StabilityParams, MpcParams
# and config/guidance.yaml (a test checks it).
name: cybership2
title: Cybership II, calibrated to the paper's X(u_d) = -0.144, Y(u_d) = -0.093 at u_d = 0.2 m/s
length: {value: 1.255, unit: m, source: 'Cybership II hull length (Skjetne, Smogeli, Fossen 2004)'}
beam: {value: 0.29, unit: m, source: 'Cybership II hull beam (Skjetne, Smogeli, Fossen 2004)'}
references:
  - 'E. Pavlov, H. Nordahl, M. Breivik, MPC-based optimal path following for underactuated vessels, 2009 (the paper)'
  - 'R. Skjetne, O. Smogeli, T. I. Fossen, Modeling, identification, and adaptive maneuvering of Cybership II, MCMC 2004'
  - 'shared spec vessel_model.md: the calibration of d22, d23 (core/model.py module docstring)'
notes: >-
  Linear damping only, as the paper's (3b) is linear in v and r. The published identification
  (Skjetne, Smogeli, Fossen 2004; used by Fredriksen and Pettersen 2006) gives X(0.2) = -0.376,
  Y(0.2) = -0.036 after the shift, not the paper's numbers; every published entry is kept and
  only d22 and d23 are solved from the paper's X(0.2) = -0.144, Y(0.2) = -0.093 (D stays
  dissipative). 2 X_d / Y_d = 3.0968 m at u_d = 0.2 m/s.
model:
  m11: {value: 25.8, unit: kg, source: 'Skjetne, Smogeli, Fossen 2004: m - X_udot'}
  m22: {value: 33.8, unit: kg, source: 'Skjetne, Smogeli, Fossen 2004: m - Y_vdot'}
  m23: {value: 1.0115, unit: kg m, source: 'Skjetne, Smogeli, Fossen 2004: m x_g - Y_rdot'}
  m33: {value: 2.76, unit: kg m^2, source: 'Skjetne, Smogeli, Fossen 2004: I_z - N_rdot'}
  d11: {value: 0.72, unit: kg/s, source: 'Skjetne, Smogeli, Fossen 2004: -X_u'}
  d22: {value: 2.8359539, unit: kg/s, source: 'calibrated: -Y_v solved from the paper''s X(0.2), Y(0.2) (published 0.8896; vessel_model.md)'}
  d23: {value: -0.5387233, unit: kg m/s, source: 'calibrated: -Y_r solved from the paper''s X(0.2), Y(0.2) (published 7.25; vessel_model.md)'}
  d32: {value: 0.0313, unit: kg m/s, source: 'Skjetne, Smogeli, Fossen 2004: -N_v'}
  d33: {value: 1.9, unit: kg m^2/s, source: 'Skjetne, Smogeli, Fossen 2004: -N_r'}
  y_delta: {value: -0.2, unit: '1/m', source: 'Skjetne, Smogeli, Fossen 2004 set as used by Fredriksen and Pettersen 2006 (vessel_model.md): sway force per unit T_r (B of (2))'}
  n_delta: {value: 1.0, unit: '1', source: 'the same set (vessel_model.md): T_r is the yaw moment it makes (B of (2))'}
  max_thrust_u: {value: 2.0, unit: N, source: 'order of the two main propellers'' surge force quoted for Skjetne, Smogeli, Fossen 2004 (core/model.py VesselParams)'}
  max_thrust_r: {value: 20.0, unit: N m, source: 'a conservative bound, not a hardware figure: the round bound above the 17.5 N m the paper''s experiment commands (core/model.py VesselParams)'}
guidance:
  u_d: {value: 0.2, unit: m/s, source: 'the paper, Section 5'}
  k_u: {value: 5.0, unit: 1/s, source: 'the paper, Section 5 (autopilot (4))'}
  k_psi: {value: 10.0, unit: 1/s^2, source: 'the paper, Section 5 (autopilot (5))'}
  k_r: {value: 6.3, unit: 1/s, source: 'the paper, Section 5 (autopilot (5))'}
  ilos_gain: {value: 0.05, unit: m/s, source: 'u_d / 4: integral LOS critically damped (core/guidance.py GuidanceParams)'}
stability:
  delta1: {value: 3.2, unit: m, source: 'the paper, Section 5 (above 2 X_d / Y_d = 3.0968 m)'}
  delta2: {value: 10.0, unit: m, source: 'the paper, Section 5'}
  delta0: {value: 6.0, unit: m, source: 'the paper, Section 5: Delta(0)'}
mpc:
  k_y: {value: 0.06, unit: 1/s, source: 'the paper, Section 5: K_y of the cost (23)'}

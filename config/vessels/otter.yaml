# Maritime Robotics Otter USV (L = 2.0 m, twin-hull, two fixed propellers): the surge-sway-yaw
# reduction of T. I. Fossen's 6-DOF model, Handbook of Marine Craft Hydrodynamics and Motion
# Control, 2nd ed., Wiley 2021, as implemented in Fossen's PythonVehicleSimulator,
# src/python_vehicle_simulator/vehicles/otter.py at commit c717e073d7a839dcb5956cf20c595132f1fa249a
# (cited below as "otter.py:<line>"). Loaded by los_mpc_guidance.core.vessels.load_vessel('otter');
# docs/vessels.md gives the derivation and the headless figures.
#
# Every number is {value, unit, source}; `model` is core/model.py's VesselParams (original body
# frame, origin CO = Fossen's coordinate origin), linear damping only.
name: otter
title: Maritime Robotics Otter USV with a 25-kg payload, 3-DOF linear reduction of Fossen (2021)
length: {value: 2.0, unit: m, source: 'otter.py:92 (L)'}
beam: {value: 1.08, unit: m, source: 'otter.py (B)'}
references:
  - 'T. I. Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., Wiley 2021 (Ch. 3 rigid body, Ch. 6 added mass and damping, Ch. 7 3-DOF manoeuvring models)'
  - 'T. I. Fossen, PythonVehicleSimulator, src/python_vehicle_simulator/vehicles/otter.py, commit c717e073d7a839dcb5956cf20c595132f1fa249a'
notes: >-
  6 DOF -> 3 DOF: heave, roll and pitch are dropped (w = p = q = 0, phi = theta = 0) and with
  them the hydrostatic restoring G (otter.py:163-189), the payload's weight and pitch moment
  g_0 (otter.py:259-263) and the sway-roll, roll-yaw and surge-pitch inertia couplings
  (M[1,3], M[3,5], M[0,4]). The payload's offset is kept only through the CG it moves
  (x_g = 0.153125 m, in m23). Kept: the rows and columns surge, sway, yaw of Fossen's
  M = M_RB + M_A (otter.py:147-160) and of the linear damping D (otter.py:196-204); the
  Coriolis-centripetal C(nu) is core/model.py's skew form of that M, which is Fossen's
  C_RB + C_A restricted to surge-sway-yaw. Dropped because core/model.py has linear damping
  only: the quadratic yaw damping -10 d33 |r| r (otter.py:290; equal to the linear term at
  |r| = 0.1 rad/s), the strip-theory cross-flow drag (otter.py:293; about -211 v|v| N in sway,
  equal to the linear term at |v| = 0.77 m/s, and -61 r|r| N m in yaw), the propeller
  dynamics (T_n = 0.1 s, otter.py:91, 304) and the asymmetric reverse thrust. The surge
  damping is linear in Fossen's model too, fitted so that full forward thrust balances it at
  Umax = 6 kn = 3.086 m/s; sway and yaw damping come from time constants (1 s), no speed.
  y_delta = 0: differential thrust makes no sway force.
model:
  m11: {value: 85.5, unit: kg, source: 'M[0,0] = m + m_p - X_udot = 55 + 25 + 5.5; m = 55 (otter.py:105), m_p = 25 (otter.py:106), X_udot = -0.1 m (otter.py:150)'}
  m22: {value: 162.5, unit: kg, source: 'M[1,1] = m + m_p - Y_vdot = 80 + 82.5; Y_vdot = -1.5 m (otter.py:151)'}
  m23: {value: 12.25, unit: kg m, source: 'M[1,5] = (m + m_p) x_g = 80 * 0.153125; x_g of the hull CG (0.2 m, otter.py:109) and payload (0.05 m, otter.py:108) mass-weighted (otter.py:110); M_RB = H^T M_RB_CG H (otter.py:147); M_A is diagonal (otter.py:157)'}
  m33: {value: 42.65145, unit: kg m^2, source: 'M[5,5] = I_z + (m + m_p) x_g^2 - N_rdot = 15.10210 + 1.87578 + 25.67357; I_z = Ig[2,2] with R66 = 0.25 L (otter.py:117, 131-132), N_rdot = -1.7 I_z (otter.py:155)'}
  d11: {value: 77.554432, unit: kg/s, source: '-X_u = 24.4 g / Umax = 239.364 N / 3.0864 m/s (otter.py:197; Umax = 6 kn, otter.py:120): full forward thrust balances the linear drag at Umax'}
  d22: {value: 162.5, unit: kg/s, source: '-Y_v = M[1,1] / T_sway, T_sway = 1 s (otter.py:118, 198)'}
  d23: {value: 0.0, unit: kg m/s, source: 'D is diagonal (otter.py:204)'}
  d32: {value: 0.0, unit: kg m/s, source: 'D is diagonal (otter.py:204)'}
  d33: {value: 42.65145, unit: kg m^2/s, source: '-N_r = M[5,5] / T_yaw, T_yaw = 1 s (otter.py:119, 202)'}
  y_delta: {value: 0.0, unit: '1/m', source: 'no sway force from the propellers: tau = [T1 + T2, 0, 0, 0, 0, -l1 T1 - l2 T2] (otter.py:277-286)'}
  n_delta: {value: 1.0, unit: '1', source: 'T_r is the yaw moment itself, -l1 T1 - l2 T2 (otter.py:284)'}
  max_thrust_u: {value: 239.364, unit: N, source: 'both propellers at n_max: 2 k_pos n_max^2 = 24.4 g (k_pos = 0.02216/2, n_max = sqrt(0.5 * 24.4 g / k_pos), otter.py:137, 139, 272); reverse is only 2 k_neg n_min^2 = 13.6 g = 133.4 N (otter.py:138, 140), not modelled (the limit is symmetric)'}
  max_thrust_r: {value: 73.62405, unit: N m, source: 'pure differential thrust, one propeller at n_max and the other at n_min: y_pont (k_pos n_max^2 + k_neg n_min^2) = 0.395 (119.682 + 66.708) (otter.py:124, 135-140); while holding the surge force d11 u_d = 116.3 N at u_d = 1.5 m/s only 48.6 N m are left'}
guidance:
  u_d: {value: 1.5, unit: m/s, source: 'chosen: about 3 kn, half the maximum 6 kn (otter.py:120); needs d11 u_d = 116.3 N, 49 % of max_thrust_u'}
  k_u: {value: 2.0, unit: 1/s, source: 'chosen: a surge loop five times slower than the propellers (1/T_n = 10 1/s, otter.py:91) and faster than the open loop d11/m11 = 0.91 1/s'}
  k_psi: {value: 1.0, unit: 1/s^2, source: 'chosen: heading loop omega_n = 1 rad/s, zeta = 1 with k_r; the paper''s 10 1/s^2 commands k_psi m33'' 0.59 rad = 245 N m at the start, saturates the 73.6 N m for 0.78 s and turns at up to 46 deg/s; with 1 1/s^2 the headless run peaks at 40.3 N m (below the 48.6 N m left at cruise) and 24.7 deg/s (docs/vessels.md)'}
  k_r: {value: 2.0, unit: 1/s, source: 'chosen: 2 zeta omega_n with omega_n = 1 rad/s, zeta = 1'}
  ilos_gain: {value: 0.375, unit: m/s, source: 'u_d / 4: integral LOS critically damped (core/guidance.py GuidanceParams)'}
stability:
  delta1: {value: 4.0, unit: m, source: 'chosen: two hull lengths; above 2 X_d / Y_d = 1.428 m at u_d and above the bound at any speed up to Umax (3.10 m at 3.086 m/s)'}
  delta2: {value: 12.0, unit: m, source: 'chosen: six hull lengths'}
  delta0: {value: 6.0, unit: m, source: 'chosen: three hull lengths, the paper''s Delta(0) in metres'}
mpc:
  k_y: {value: 0.45, unit: 1/s, source: 'chosen: the paper''s K_y = 0.06 1/s scaled with u_d (0.06 * 1.5 / 0.2), so K_y Delta(0) / u_d = 1.8 as in the paper; with 0.06 the MPC slows the Otter down (docs/vessels.md)'}
plausibility:
  max_speed: {value: 3.5, unit: m/s, source: 'chosen: above the model''s top speed max_thrust_u / d11 = 3.086 m/s (the odometry gate must pass the vessel at full thrust, core/plausibility.py), with 0.4 m/s for a current; the default 3.0 m/s is below it'}

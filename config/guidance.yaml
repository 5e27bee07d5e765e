# los_mpc_guidance: the default deployment. One block per node name, plus `/**` for what all
# nodes share (vessel model, guidance, stability constraints, path). Node blocks come after the
# shared one. Units SI, angles in rad; positions and courses in the REP-105 odom frame (ENU).
#
# The scenario: the paper's experiment (Section 5) rotated into ENU - the path runs through the
# origin along odom +x (course 0), the vessel starts at x = 0, y = -4 (4 m to starboard of the
# path direction, so the paper's y(0) = +4), yaw 0, u = u_d, Delta(0) = 6.
# Floating-point parameters must be written with a decimal point (10.0, not 10). Where a node
# block repeats a shared parameter, the later entry in the file wins: e.g. a model-mismatch
# study puts other `vessel:` values into the vessel_plant block (the plant's "true" vessel),
# while autopilot and planner keep the shared nominal model.
/**:
  ros__parameters:
    vessel:            # Cybership II, calibrated to X(u_d) = -0.144, Y(u_d) = -0.093 (core/model.py)
      m11: 25.8
      m22: 33.8
      m23: 1.0115
      m33: 2.76
      d11: 0.72
      d22: 2.8359539
      d23: -0.5387233
      d32: 0.0313
      d33: 1.9
      y_delta: -0.2
      n_delta: 1.0
      max_thrust_u: 2.0    # N, actuator limit |T_u| (core/model.py: source)
      max_thrust_r: 20.0   # N m, |T_r|: a conservative bound, not a hardware figure
    guidance:
      u_d: 0.2         # m/s
      k_u: 5.0         # 1/s
      k_psi: 10.0      # 1/s^2
      k_r: 6.3         # 1/s
    stability:         # Theorem 1: 2 X_d/Y_d = 3.097 < delta1 < delta2
      delta1: 3.2      # m
      delta2: 10.0     # m
      delta_bar: 10.0  # m/s
      alpha: 0.9999
    path:              # odom frame (ENU)
      x0: 0.0          # m
      y0: 0.0          # m
      course: 0.0      # rad, CCW from odom +x
    plausibility:      # odometry the vessel cannot have is dropped (core/plausibility.py)
      max_position: 100000.0  # m, |x|, |y| from the odom origin
      max_speed: 3.0          # m/s, through the water and between two fixes (incl. current)
      max_yaw_rate: 15.0      # rad/s, above the model's top yaw rate at max_thrust_r (11.0)
      jump_tolerance: 1.0     # m, on top of max_speed * dt
      jump_reset: 5.0         # s without an accepted fix: the next one is a new reference
    lockstep:          # scripts/run_stack.sh turns it on (its default mode); README, "Two modes"
      enabled: false
      mu_period: 1.0   # s, = mpc.sample_time of the planner
      with_planner: true
      timeout: 10.0    # wall s the plant waits for a node
      on_timeout: stop # or free_run

vessel_plant:
  ros__parameters:
    dt: 0.005          # s, the paper's step
    integrator: euler
    odom_rate: 50.0    # Hz
    cmd_timeout: 0.5   # s
    publish_clock: false
    real_time_factor: 1.0
    initial:
      x: 0.0           # m (east)
      y: -4.0          # m (north): 4 m to starboard of the path
      yaw: 0.0         # rad
      u: 0.2           # m/s (= u_d)
      v: 0.0
      r: 0.0
    current:
      x: 0.0           # m/s
      y: 0.0

autopilot:
  ros__parameters:
    trigger: timer       # own timer at control_rate; odom: on each odometry message (lower
                         # latency, but a flood of foreign odometry starves it: see README)
    control_rate: 50.0   # Hz
    delta0: 6.0          # m
    clamp_per_step: true
    mu_timeout: 2.5      # s (2.5 planner periods)
    odom_timeout: 0.5    # s

mpc_planner:
  ros__parameters:
    deadline: 0.5        # s after each tick (node time; at x10 sim speed that is 50 ms of wall time)
    mpc:
      sample_time: 1.0   # s, T_s = the planner period
      horizon: 13        # H_p
      k_y: 0.06
      k_delta: 5.0e-07
      k_mu: 1.0e-05
      # integrator, substep, max_iter, tolerances, qp_solver: the core's defaults (MpcParams)

mcap_recorder:
  ros__parameters:
    # output_dir is not set here on purpose: a --params-file value would win over the
    # `-p output_dir:=...` that scripts/run_stack.sh gives (default runs/bags/los_mpc_<UTC time>)
    topics: [odom, cmd/surge, cmd/rudder, cmd/stamped, guidance/mu, guidance/mu_stamped,
             guidance/delta, guidance/cross_track_error, guidance/state,
             guidance/predicted_delta, guidance/mu_bounds, /diagnostics, /clock,
             guidance/route_active, guidance/predicted_path, guidance/los_point,
             visualization/hull, guidance/tick]
    all: false               # true: every discovered topic (also later ones) except `exclude`
    exclude: [/rosout, /parameter_events]
    chunk_size_kb: 64        # KiB (uncompressed) per zstd chunk
    chunk_interval_s: 1.0    # s (steady clock): a chunk is closed at least this often, so kill -9 loses <= 1 s
    compression: zstd        # or none
    split_size_mb: 0.0       # MiB per file, 0 = no split
    split_duration_s: 0.0    # s of log time per file, 0 = no split
    discovery_period_s: 0.2  # s, ROS graph poll
    qos_depth: 10000         # keep-last depth of every subscription: a slow recorder buffers

# The simulated cell for integration tests: a third of the camera resolution (the same field of
# view), lockstep time, a few objects, journal under /tmp.
camera:
  backend: sim
  intrinsics: {width: 816, height: 683, fx: 800, fy: 800, cx: 407.5, cy: 341, k1: 0, k2: 0, p1: 0, p2: 0, k3: 0}
  view_pose: {xyz_m: [0.65, 0.10, 0.95], abc_deg: [0, 0, 180]}
scanner:
  backend: sim
  points_per_profile: 640
sim:
  seed: 3
  objects: 4
  mix: pellets
  lockstep: true
perception:
  region_profile: pellets
  disturbance: {threshold: 25, open_px: 1, dilate_px: 3, min_changed_px: 10}
rsi:
  listen_port: 0
  lock_memory: false
  rt_priority: 0
  link_timeout_ms: 100
  limits: {max_velocity_mps: 0.8, max_acceleration_mps2: 3.0, max_jerk_mps3: 30.0, max_angular_velocity_dps: 120,
           max_angular_acceleration_dps2: 600, max_angular_jerk_dps3: 6000, max_step_mm: 4.0, max_step_deg: 0.6}
  kinematics: {base_in_root: {xyz_m: [0.25, 0.0, -0.20], abc_deg: [0, 0, 0]}, reference_deg: [0, -90, 90, 0, 90, -90]}
sim_robot:
  max_axis_speed_mps: 1.5
controller:
  journal: /tmp/bincell_test_journal.jsonl
  control_socket: ""          # tests that need one set their own path
telemetry:
  lcm_url: ""                 # tests that watch the telemetry set memq://

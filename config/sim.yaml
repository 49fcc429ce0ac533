# bincell: the simulated cell (embedded default of every executable).
# Units are SI unless a key's name says otherwise (_mm, _deg, _us, _ms, _hz).
logging:
  level: info

frames:                      # hand-eye calibrations on the flange E
  T_E_L: {xyz_m: [0.0, 0.0, 0.05], abc_deg: [0, 0, 0]}     # laser line scanner
  T_E_C: {xyz_m: [0.0, 0.10, 0.05], abc_deg: [0, 0, 0]}    # camera
  T_E_T: {xyz_m: [0.0, 0.0, 0.25], abc_deg: [0, 0, 0]}     # suction cup tip

bin:
  T_B_bin: {xyz_m: [0.65, 0.0, 0.0], abc_deg: [0, 0, 0]}
  inner_size_m: [0.60, 0.40]
  wall_height_m: 0.25
  wall_thickness_m: 0.012

camera:
  backend: sim
  intrinsics: {width: 2448, height: 2048, fx: 2400, fy: 2400, cx: 1223.5, cy: 1023.5,
               k1: -0.05, k2: 0.01, p1: 0.0, p2: 0.0, k3: 0.0}
  exposure_us: 8000
  gain_db: 0
  trigger: software
  timeout_ms: 1000
  view_pose: {xyz_m: [0.65, 0.10, 0.95], abc_deg: [0, 0, 180]}

scanner:
  backend: sim
  points_per_profile: 1280
  rate_hz: 1000              # a rate a scanCONTROL 29xx delivers over this depth range (the fast models reach ~2000)
  fan_angle_deg: 60          # with scan.flange_height_m 0.85 the fan spans the bin length up to the rim
  z_min_m: 0.20
  z_max_m: 0.90
  baseline_m: 0.10
  timeout_ms: 200

sim:
  seed: 1
  objects: 20
  mix: mixed
  standing_fraction: 0.2
  range_noise_m: 0.0001
  outlier_fraction: 0.002
  lockstep: false

scan:                        # the laser sweep over the bin
  flange_height_m: 0.85
  margin_m: 0.03
  speed_mps: 0.6             # 0.6 mm between profiles at scanner.rate_hz 1000, about the spacing along the line (a square grid)

rsi:                         # the endpoint; the simulated robot talks to it over UDP loopback
  listen_address: 127.0.0.1
  listen_port: 0             # any free port (the simulated robot is told which)
  robot_address: 127.0.0.1
  cycle_ms: 4
  busy_poll_us: 200          # poll without sleeping from 200 us before each packet is due until 200 us after
  standby_cpu: -1            # one answer thread in the simulated cell; rsi-bench adds one on the other core unless --standby-cpu -1
  cover_after_us: 0          # with a standby: cover a cycle held up past cycle_ms / 4 (the last answer again)
  lock_memory: false
  limits:
    max_velocity_mps: 0.8
    max_acceleration_mps2: 3.0
    max_jerk_mps3: 30.0
    max_angular_velocity_dps: 120
    max_angular_acceleration_dps2: 600
    max_angular_jerk_dps3: 6000
    max_step_mm: 4.0
    max_step_deg: 0.6

  kinematics:                # KR 5 arc (defaults); B is the cell frame of the bin
    base_in_root: {xyz_m: [0.25, 0.0, -0.20], abc_deg: [0, 0, 0]}   # robot 25 cm behind, on a 20 cm riser
    reference_deg: [0, -90, 90, 0, 90, -90]   # flange down gives A6 = +-180: take -180, so the sensor turn for the complementary sweep stays within +-350

sim_robot:
  max_axis_speed_mps: 1.5

controller:
  journal: out/sim/journal.jsonl
  control_socket: out/sim/control.sock   # cellctl --config config/sim.yaml status|pause|resume|stop

telemetry:
  lcm_url: "memq://"         # in-process; tools/run-sim.sh --monitor publishes on multicast inside a private network namespace

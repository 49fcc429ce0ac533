# bincell: template for a real cell. Copy, edit, then check with
#   build/bin/cell-controller --config my-cell.yaml --check-config
# Units are SI unless a key's name says otherwise (_mm, _deg, _us, _ms, _hz).
# Every key is optional (the default is shown) unless marked REQUIRED.

logging:
  level: info                # trace | debug | info | warn | error | off
  file: ""                   # also log to this file; empty: console (journald) only

frames:                      # hand-eye calibrations: transforms of sensor frames on the flange E
  T_E_L:                     # laser line scanner frame L (laser plane = L x-z, z along the beam)
    xyz_m: [0.0, 0.0, 0.05]  # translation, metres, in E
    abc_deg: [0, 0, 0]       # KUKA A, B, C in degrees: R = Rz(A) Ry(B) Rx(C)
  T_E_C:                     # camera frame C (OpenCV convention: z optical axis, y down)
    xyz_m: [0.0, 0.10, 0.05]
    abc_deg: [0, 0, 0]
  T_E_T:                     # tool frame T: suction cup tip, z along the rod
    xyz_m: [0.0, 0.0, 0.25]
    abc_deg: [0, 0, 0]

bin:
  T_B_bin:                   # bin frame in the robot base: origin at the inner floor centre, z up
    xyz_m: [0.65, 0.0, 0.0]
    abc_deg: [0, 0, 0]
  inner_size_m: [0.60, 0.40] # inner length (bin x) and width (bin y), 0.05 .. 3
  wall_height_m: 0.25        # from the inner floor, 0.01 .. 2
  wall_thickness_m: 0.012    # 0.001 .. 0.2

camera:
  backend: aravis            # sim | aravis
  serial: ""                 # open by serial instead of address (needs allow_discovery)
  allow_discovery: false     # permit GigE Vision broadcast discovery; never needed with an address
  address: 192.168.10.20     # REQUIRED with backend aravis and no serial: numeric IPv4 of the camera
  intrinsics:                # from your calibration (OpenCV model)
    width: 2448              # pixels
    height: 2048
    fx: 2400                 # focal lengths, pixels
    fy: 2400
    cx: 1223.5               # principal point, pixels
    cy: 1023.5
    k1: 0.0                  # radial distortion
    k2: 0.0
    p1: 0.0                  # tangential distortion
    p2: 0.0
    k3: 0.0
  exposure_us: 8000          # 1 .. 1e6
  gain_db: 0                 # 0 .. 48
  trigger: software          # software | hardware | free_run
  timeout_ms: 1000           # grab timeout, 1 .. 60000
  view_pose:                 # flange pose T_B_E from which the camera images the whole bin
    xyz_m: [0.65, 0.10, 0.95]
    abc_deg: [0, 0, 180]
  pixel_format: Mono8        # Mono8 | Mono16 | RGB8 | BGR8 | BayerRG8 | BayerGR8 | BayerGB8 | BayerBG8 (converted to grey; others refused)
  hardware_trigger_source: Line1   # the input line used with trigger: hardware
  frame_rate_hz: 0           # free-run rate; 0 keeps the camera's own
  packet_size: 0             # GigE packet size in bytes; 0 negotiates the largest that passes
  buffers: 8                 # stream buffer pool, allocated once at start
  reconnect_min_ms: 200      # after the camera is lost: retry after this, doubling ...
  reconnect_max_ms: 5000     # ... up to this

scanner:
  backend: scancontrol       # sim | scancontrol
  address: 192.168.10.21     # REQUIRED with backend scancontrol: numeric IPv4 of the sensor
  points_per_profile: 1280   # 16 .. 4096 (scanCONTROL 29xx: 1280, 640, 320, 160)
  rate_hz: 300               # profiles per second, 1 .. 10000
  fan_angle_deg: 50          # full opening angle of the laser fan, 1 .. 120. The line must span the
                             # bin length at rim height: 2 * (H_L - rim) * tan(fan / 2) >= inner length
  z_min_m: 0.20              # measuring range along the beam (must be below z_max_m)
  z_max_m: 0.90
  baseline_m: 0.10           # triangulation base: receiver offset along L y
  timeout_ms: 200            # profile timeout, 1 .. 60000
  profile_mode: quarter      # full (64 B/point) | quarter (16) | pure (4) | container (rows of pure);
                             # must match the profile config set on the sensor (the frame size is checked)
  container_profiles: 32     # container mode: profiles per frame
  scale_mm: 0.002            # per model: 2900-10 0.0005, -25 0.001, -50 0.002, -100 0.005
  offset_mm: 95.0            # per model: 2900-10 55, -25 65, -50 95, -100 250
  exposure_us: 100           # shutter time, 1 .. 40950 (rate = 1 / (exposure + idle))
  idle_us: 0                 # 0: 1 / rate_hz - exposure_us
  trigger: internal          # internal | external (encoder or trigger input)
  buffers: 64                # stream buffer pool

scan:                        # the laser sweep over the bin (along bin y; the line runs along bin x)
  flange_height_m: 0.75      # flange above the bin floor, 0.1 .. 3
  margin_m: 0.03             # beyond the inner width on each side, 0 .. 0.5
  speed_mps: 0.09            # 0.001 .. 2; profile spacing = speed / scanner.rate_hz
  abc_deg: [0, 0, 180]       # flange orientation in the bin frame (C = 180: looking down)

perception:
  crop: {wall_margin_m: 0.006, floor_margin_m: 0.003}   # drop points near inner walls / below this height
  scale: auto                # auto: voxel_m, normal_radius_m and estimator.inlier_m below are the
                             # finest used; a sparser or noisier cloud (measured: point spacing from
                             # points per voxel, noise from second differences along the rows) enlarges
                             # them by scale_rule. fixed: exactly as given
  scale_rule: {voxel_per_spacing: 1.0, voxel_per_noise: 2.5, normal_radius_per_noise: 6,
               inlier_per_noise: 3, max_voxel_m: 0.01}
  voxel_m: 0.002             # voxel down-sampling edge
  outliers: {k: 8, std_mul: 2.0}   # statistical outlier removal: k neighbours, mean + std_mul * sigma
  normal_radius_m: 0.005     # PCA normals and curvature from neighbours within this radius
  region_profile: general    # pellets | general: which region-growing thresholds to use
  pellets: {angle_deg: 15, curvature: 0.04, min_size: 40, max_size: 200000, retry_curvature: 0.15}
  general: {angle_deg: 20, curvature: 0.05, min_size: 60, max_size: 400000, retry_curvature: 0.15}
                             # retry_curvature: what is left in regions below min_size is grown again
                             # with this seed threshold (a glossy or metal face too rough to seed)
  planar_curvature_max: 0.004  # patch PCA surface variation below this: a planar (top) face
  estimator:
    method: msac             # msac | ransac | deterministic | pcl (reference, slow)
    inlier_m: 0.0008         # metric inlier threshold |distance to axis - r|
    normal_deg: 20           # normal-angle inlier test
    confidence: 0.999        # adaptive iteration count
    max_iterations: 2000
    min_radius_m: 0.004      # radius search range (no prior size needed inside it)
    max_radius_m: 0.08
    seed: 1
    known_radius_m: 0.012    # deterministic baseline only: the object's size
    known_length_m: 0.05
  top_face:                  # standing objects: circles in the camera image
    prior_slope: 0.5         # radius prior = slope * min(patch length, breadth) + intercept
    prior_intercept: 0.0005
    prior_tolerance: 0.3     # Hough radius range from the patch size: prior * (1 - tol .. 1 + 2 tol)
    rim_tolerance: 0.08      # ... and around the laser rim's circle, when there is one: rim * (1 +- tol)
    mask_margin_px: 12       # the search mask reaches this far past the largest circle and fades out
    outer_edge_ratio: 1.15   # the circle widens to the outermost concentric edge all round out to this
                             # ratio (a can's lid inside its rim, a pellet's face inside its chamfer)
    clahe_clip: 2.0
    canny_high: 60
    accumulator: 12
    max_tilt_deg: 35         # steeper planar patches are end caps, not top faces
    max_coplanar_ring: 0.5   # a face whose surroundings (ring_per_voxel voxels wide) continue its
    ring_per_voxel: 2.5      # plane (level with it, facing within 30 deg as it does) for more than
                             # this share is a piece of a larger plane (a table)
    rim_drop_per_noise: 4.0  # "continue": within max(this x noise, rim_drop_per_voxel x voxel)
    rim_drop_per_voxel: 1.5
    rim_min_points: 8        # laser only: the face's circle through its rim points that nothing higher
    rim_min_coverage: 0.25   # covers (seeded robust fit), when 8+ of 72 sectors give such points
    rim_tolerance_per_voxel: 1.0   # covering a quarter of the circle; points off it by a voxel left out
    rim_bias_per_voxel: 0.85       # outermost voxel centroids lie inside the rim: added to the radius
    rim_raw: true            # then refitted through the raw scan's outermost in-plane points (sub-voxel), again about its own result until it settles
    rim_raw_tolerance_per_spacing: 1.0   # raw rim points off the circle by more than this x spacing left out
    rim_raw_bias_per_spacing: 0.3   # the outermost sample lies this x spacing inside the true edge: added
    rim_raw_over_image: 0.25 # the raw rim replaces the camera's circle where it covers this share of it
    recess_max_m: 0.006      # a face inside a rim at most this much higher all around is a lid: the
                             # top's circle is the rim's
    step_normal_deg: 10      # a region not planar as a whole is a face when min_flat_core of its points
    min_flat_core: 0.5       # have normals within step_normal_deg of its plane (a lid with its rim)
    planar_rms_per_noise: 1.0  # also planar: within this x the measured noise of its plane (RMS), not
                             # a strip (a small face seen by a noisy sensor: a dark pellet's top)
    min_centre_fill: 0.25    # points near the centre vs that disc's area share: below, a ring (an open
                             # tube's end), not graspable
    require_rim: true        # a face whose circle only the patch size gave (no rim, no image) is not graspable
    ring_detect: true        # open tube ends from the points no region took: linked where they rise
    ring_min_points: 20      # less than ring_max_slope_deg, 20+ of them in a plane facing the sensor on
    ring_max_slope_deg: 30   # a circle covering ring_min_coverage, nothing inside at their height: a
    ring_min_coverage: 0.5   # top face, not graspable ("a ring, no face in the middle")
  quality:                   # every cylinder fit, before it may be picked (else "refusal" says why)
    min_inlier_ratio: 0.5    # inliers / patch points
    min_arc_deg: 40          # visible arc of the section
    flat_ratio: 4.0          # the patch's plane RMS must exceed this x max(fit RMS, measured noise)
    max_rms_per_noise: 2.0   # the fit's residual RMS at most this x the measured noise
    max_axial_normal: 0.06   # median |inlier normal . axis| at most this (a cone's normals are not)
    max_taper: 0.07          # the section's radius (each half of the inliers along the axis) changes by at most this per metre of axis (a cone's grows)
  coaxial:                   # one detection per object: pieces coaxial within angle_deg and
    merge: true              # max(min_offset_m, offset_per_radius x radius), at most
    angle_deg: 5             # max_gap_per_radius x radius apart: equal radii (same_radius_ratio)
    min_offset_m: 0.002      # merged (length over all pieces, length_seen), a piece thinner than
    offset_per_radius: 0.12  # neck_ratio x the other is a neck (not graspable); a standing
    max_gap_per_radius: 4.0  # object's side goes into its top face, as do two top faces on one circle
    max_hidden_gap_per_radius: 12.0  # farther apart, up to this: merged only when nothing was seen
                             # through the gap where the object would be (an occluder or a shadow)
    same_radius_ratio: 0.1
    neck_ratio: 0.75
  graspability: {cup_diameter_m: 0.016, min_extent_factor: 1.0}
  disturbance: {threshold: 25, open_px: 2, dilate_px: 6, min_changed_px: 30}
  uncertainty:               # the pose covariance of each estimate (first-order propagation);
                             # fit-uncertainty refits the calibration sigmas from the journal
    range_sigma_m: 0.0001    # laser range noise, 1 sigma
    scanner_translation_sigma_m: 0.0005   # hand-eye calibration of the scanner, per axis
    scanner_rotation_sigma_deg: 0.05
    camera_translation_sigma_m: 0.0005    # ... and of the camera (top faces centred from the image)
    camera_rotation_sigma_deg: 0.05
    repeatability_m: 0.00005 # robot repeatability, 1 sigma per axis
    profile_spacing_m: 0.0003  # scan speed / profile rate
    point_pitch_m: 0.0005    # point spacing along the laser line
    level: 0.95              # confidence of the ellipsoid (chi-square, 3 dof)
    grid_step_m: 0.00075     # correction grid step; at most twice the cup's position tolerance
    grid_max_points: 64

rsi:                         # the robot link (see config/rsi/ for the robot side)
  listen_address: 192.168.10.10   # REQUIRED for a real cell: this PC's address on the robot network (numeric;
                                  # 0.0.0.0: every interface); the default 127.0.0.1 serves the simulated robot
  listen_port: 49152
  robot_address: 192.168.10.11    # REQUIRED for a real cell: only packets from here are answered; others dropped
                                  # and counted (the default 127.0.0.1 is the simulated robot)
  sentype: ImFree            # = SENTYPE of the robot-side config
  mode: cartesian            # cartesian | axis
  correction_tag: ""         # RKorr (cartesian); AK or AKorr (axis), as the robot config names it;
                             # "": the mode's default (RKorr, or AK as ROS-style configs use)
  send_stop: true            # the robot config declares <Stop>
  stop_tag: Stop
  digout_tag: DiO            # vacuum valve output
  digin_tag: DiL             # vacuum sensor input
  digin_bit: 0
  cycle_ms: 4                # 4 (RSI 3.x #IPO_FAST) or 12 (#IPO, KR C2)
  link_timeout_ms: 100       # silence after which the link counts as lost (hold, then stop)
  rt_priority: 80            # SCHED_FIFO priority of the RSI thread (needs CAP_SYS_NICE)
  cpu: -1                    # pin the RSI thread to this CPU; -1: no pinning
  standby_cpu: -1            # a standby answer thread on another CPU, for when rsi.cpu is taken away; -1: none
  cover_after_us: 0          # with a standby: a cycle its thread has not answered this long after taking the packet
                             # is answered by the other thread with the last answer again (the robot holds);
                             # 0: cycle_ms / 4; -1: never
  busy_poll_us: 0            # poll without sleeping from this long before each packet is due (last + cycle_ms)
                             # until as long after: no wake-up latency for 2 x that of CPU per cycle; 0: sleep.
                             # 200 on a cell PC with a CPU to spare (rsi-bench measures the difference)
  lock_memory: true          # mlockall (needs CAP_IPC_LOCK)
  workspace_min_m: [0.2, -0.6, 0.0]   # box the flange can never leave, base frame
  workspace_max_m: [1.2, 0.6, 1.4]
  limits:                    # trajectory limits and the per-cycle clamp
    max_velocity_mps: 0.25
    max_acceleration_mps2: 1.0
    max_jerk_mps3: 10.0
    max_angular_velocity_dps: 45
    max_angular_acceleration_dps2: 180
    max_angular_jerk_dps3: 1800
    max_step_mm: 1.2         # no correction changes by more than this per cycle
    max_step_deg: 0.3
    max_axis_step_deg: 0.3   # axis mode: no AK value changes by more than this per cycle
  kinematics:                # the arm (KR 5 arc shipped): every pick is checked for reach first;
                             # in axis mode the endpoint solves IK for every cycle
    model: KR 5 arc
    shoulder_offset_m: 0.180 # A1 axis to A2 axis
    shoulder_height_m: 0.400 # base plate to A2 axis
    upper_arm_m: 0.600       # A2 to A3
    forearm_m: 0.620         # A3 to the wrist centre
    elbow_offset_m: 0.120    # the A3 offset, perpendicular to the forearm
    flange_m: 0.115          # wrist centre to the flange face
    min_deg: [-155, -180, -15, -350, -130, -350]   # software limit switches A1..A6
    max_deg: [155, 65, 158, 350, 130, 350]
    max_speed_dps: [154, 154, 228, 343, 384, 721]   # axis speeds A1..A6 (data sheet): motions are slowed to keep them
    wrist_singularity_margin_deg: 5   # |A5| below this is refused
    reach_margin_m: 0.005
    reference_deg: [0, -90, 90, 0, 90, 0]   # picks the IK branch (and the turn of A4/A6) when
                             # nothing else does; flange-down poses give A6 = +-180, choose the
                             # sign that leaves room for the sensor turns the cell makes
    base_in_root: {xyz_m: [0, 0, 0], abc_deg: [0, 0, 0]}   # the RSI base frame in $ROBROOT

gripper:
  rod_radius_m: 0.012        # the rod as a cylinder in the approachability checks
  rod_length_m: 0.25
  clearance_m: 0.003
  vacuum_confirm_ms: 60      # wait for the vacuum sensor after switching on

controller:
  approach_distance_m: 0.06  # straight descent along the approach normal
  press_depth_m: 0.002       # past the estimated surface
  safe_height_m: 0.45
  max_tilt_deg: 45           # approachability: largest tilt searched for cylinders
  max_face_tilt_deg: 10      # ... and for top faces (up to 10: a face by the robot's own wall is wrist-singular straight down)
  tilt_step_deg: 5
  max_off_normal_deg: 10     # cylinders: lean off the normal along the axis when the walls block
                             # every tilt about it (within what the cup tolerates)
  max_retries: 2             # retries of a failed pick inside its uncertainty
  retry_offset_m: 0.002
  retry_mode: grid           # grid: retries walk the correction grid inside the confidence
                             # ellipsoid, most likely first; fixed: retry_offset_m steps
  max_scans_without_pick: 2  # stop when fresh scans keep finding nothing pickable
  robot_timeout_ms: 5000     # waiting for the first RSI packet
  motion_timeout_s: 60       # the longest any one motion may take
  stall_timeout_s: 3.0       # a motion whose command and arm stand still this long has stalled (fails, with the reason)
  journal: /var/lib/bincell/journal.jsonl   # append-only, fsync per pick; counters resume from it
  place_pose: {xyz_m: [0.65, 0.42, 0.45], abc_deg: [0, 0, 180]}   # flange pose where parts are released
  transit_clearance_m: 0.02  # to the place, the arm lifts until the held part (a standing one down to
                             # the floor it stood on) is this far above the rim, then crosses
  standing_body_radius_m: 0.05  # ... a standing object taken at least this wide below its top (a
                             # bottle is wider than its cap)
  hidden_end_max_m: 0.15     # ... a lying one up to this much longer at each end the scan did not see end
                             # (covered by another object, or not seen at all)
  disturbance_gap_m: 0.03    # the camera looks for moved objects before a pick only when the next object
                             # is closer than this to one picked or pressed on since it last looked
  plan_during_place: true    # the next pick is chosen while the arm carries the last part to the place
  control_socket: /run/bincell/control.sock   # cellctl status|pause|resume|stop ("" = none)
  bin_check:                 # every fresh full scan locates the bin (floor, walls, rims)
    enabled: true
    warn_m: 0.002            # a floor corner this far from bin.T_B_bin: a warning
    warn_deg: 0.3
    hold_m: 0.005            # this far: the cell holds (pauses itself) before picking: put it back and resume
    hold_deg: 1.0

telemetry:
  lcm_url: "udpm://239.255.76.67:7667?ttl=1"   # "" disables; ttl=0 keeps it on this machine
  queue_capacity: 512        # messages beyond this are dropped and counted, never waited for
  channel_prefix: BINCELL_

sim:                         # used only by the simulated backends
  seed: 1
  objects: 20                # 0 .. 200
  mix: pellets               # pellets | general | mixed
  lockstep: false            # virtual time: the simulated robot advances the clock per cycle
  realism:                   # what real scans and bins have (all off here; bench-accuracy's
    mixed_pixels: 0.0        # realistic experiment turns them on): points between the surfaces of a
    incidence_dropout: 0.0   # depth edge, dropout x (incidence / 90 deg)^2, saturation near the mirror
    glint: 0.0               # direction on metal and gloss (within glint_deg), dark-material dropout,
    glint_deg: 10            # ghosts (the line's mirror image in a wall), range noise x
    dark_dropout: 0.0        # (z / mid-range)^noise_exponent, the receiver cutting fan_edge_deg off
    wall_ghost: 0.0          # each end of the fan; shapes: chamfered pellets, cans with rims, lids
    noise_exponent: 0.0      # and domes, open tubes, metal; standing_quota: standing_fraction is each
    fan_edge_deg: 0.0        # bin's share
    shapes: false
    standing_quota: false

calibration:                 # commissioning (cell-calibrate; README "Commissioning the sensors")
  sphere:                    # a ceramic sphere on a post in the cell, outside the bin
    radius_m: 0.0125         # its certified radius
    centre_m: [0.60, -0.36, 0.10]   # where it stands in B, within about 2 cm (cell-calibrate laser writes the measured one)
  laser:                     # views on rings of tilt around the sphere, each a slow sweep across it
    standoff_m: 0.35         # laser to sphere centre (varied +-25 % from view to view)
    max_tilt_deg: 30         # the outer ring's tilt from straight down (the inner ring: half)
    azimuths: 4              # views per ring (each at two spins), plus three straight down
    line_offset: 0.6         # tilted views see the sphere this fraction of the way to the fan's end
    sweep_speed_mps: 0.05
    sweep_margin_m: 0.025    # the sweep starts and ends this far beyond the sphere
    move_speed_mps: 0.3      # between sweeps, via the pose home_height_m above the sphere
    home_height_m: 0.5
    max_condition: 10000     # a pose set whose normalised problem is worse is refused before moving
    reject_sigmas: 4         # points farther off the sphere than this many robust sigmas are outliers
  camera:                    # a chessboard lying still in the cell (on the empty bin's floor)
    corners: [9, 6]          # inner corners along the board's x and y
    square_m: 0.02
    board_pose: {xyz_m: [0.57, -0.05, 0.002], abc_deg: [0, 0, 0]}   # roughly: its first inner corner, z out of the board
    distance_m: 0.55         # camera to the board's middle (varied +-15 %)
    max_tilt_deg: 40         # the outer ring of views; the inner ring at half
    azimuths: 8              # views per ring, plus two straight down
    move_speed_mps: 0.3
    max_rms_px: 1.0          # an image reprojecting worse than this and 3x the median is left out
    bootstrap: 200           # solutions made again (corners' residuals, the arm's repeatability) for T_E_C's 1-sigma (about 0.1 s each;
                             # the sigma's own Monte Carlo error is about 1/sqrt(2 x this): 5 %); under 2: the corners' own only

hmi:                         # cell-hmi, the operator's web page (README "The operator's page")
  listen: 127.0.0.1:8480     # loopback: the panel PC's own browser; any other address needs token_sha256
  token_sha256: ""           # SHA-256 of the operator's token (echo TOKEN | cell-hmi --hash-token)
  update_hz: 20              # the most live updates per second to each page
  max_clients: 16            # pages streaming at once
  cells: []                  # empty: this config's cell; or [{name, lcm_url, channel_prefix, control_socket}, ...]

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

scanner:
  backend: scancontrol       # sim | scancontrol
  address: 192.168.10.21     # REQUIRED with backend scancontrol: numeric IPv4 of the sensor
  points_per_profile: 1280   # 16 .. 4096 (scanCONTROL 29xx: 1280, 640, 320, 160)
  rate_hz: 300               # profiles per second, 1 .. 10000
  fan_angle_deg: 50          # full opening angle of the laser fan, 1 .. 120
  z_min_m: 0.20              # measuring range along the beam (must be below z_max_m)
  z_max_m: 0.90
  baseline_m: 0.10           # triangulation base: receiver offset along L y
  timeout_ms: 200            # profile timeout, 1 .. 60000

scan:                        # the laser sweep over the bin (along bin y; the line runs along bin x)
  flange_height_m: 0.75      # flange above the bin floor, 0.1 .. 3
  margin_m: 0.03             # beyond the inner width on each side, 0 .. 0.5
  speed_mps: 0.09            # 0.001 .. 2; profile spacing = speed / scanner.rate_hz
  abc_deg: [0, 0, 180]       # flange orientation in the bin frame (C = 180: looking down)

sim:                         # used only by the simulated backends
  seed: 1
  objects: 20                # 0 .. 200
  mix: mixed                 # pellets | general | mixed
  lockstep: false            # virtual time: the simulated robot advances the clock per cycle

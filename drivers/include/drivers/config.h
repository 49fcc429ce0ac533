#pragma once
// Config structs of the drivers module: camera, line scanner and the simulated cell.
#include <string>

#include "common/camera_model.h"
#include "common/config_types.h"

namespace cell {

struct IntrinsicsConfig {
  CameraIntrinsics k;
  template <class V>
  void visit(V& v) {
    v("width", k.width, 16, 16384);
    v("height", k.height, 16, 16384);
    v("fx", k.fx, 1.0, 1e6);
    v("fy", k.fy, 1.0, 1e6);
    v("cx", k.cx, -1e5, 1e5);
    v("cy", k.cy, -1e5, 1e5);
    v("k1", k.k1, -10.0, 10.0);
    v("k2", k.k2, -10.0, 10.0);
    v("p1", k.p1, -1.0, 1.0);
    v("p2", k.p2, -1.0, 1.0);
    v("k3", k.k3, -10.0, 10.0);
  }
};

/// Which driver runs the camera (camera.backend) and the scanner (scanner.backend).
enum class CameraBackend { Sim, Aravis };
enum class ScannerBackend { Sim, ScanControl };
inline const char* toString(CameraBackend b) { return b == CameraBackend::Sim ? "sim" : "aravis"; }
inline const char* toString(ScannerBackend b) { return b == ScannerBackend::Sim ? "sim" : "scancontrol"; }

struct CameraConfig {
  CameraBackend backend = CameraBackend::Aravis;  // the simulated camera only when the config says sim
  std::string address;          ///< numeric IPv4 of a GigE camera (aravis)
  std::string serial;           ///< or its serial number (aravis, needs discovery)
  bool allow_discovery = false; ///< aravis: permit broadcast discovery to find `serial`
  IntrinsicsConfig intrinsics;
  double exposure_us = 8000;
  double gain_db = 0;
  std::string trigger = "software";  ///< software | hardware | free_run
  int timeout_ms = 1000;
  PoseConfig view_pose{{0.65, 0.10, 0.95}, {0, 0, 180}};  ///< T_B_E where the camera images the bin
  // aravis backend
  std::string pixel_format = "Mono8";  ///< Mono8, Mono16, RGB8, BGR8 or a Bayer8 format (converted to grey)
  std::string hardware_trigger_source = "Line1";  ///< the input line of trigger: hardware
  double frame_rate_hz = 0;            ///< free-run rate; 0 leaves the camera's setting
  int packet_size = 0;                 ///< GigE packet size in bytes; 0 negotiates the largest
  int buffers = 8;                     ///< pre-allocated stream buffers
  int reconnect_min_ms = 200;          ///< back-off after the camera is lost, doubling up to max
  int reconnect_max_ms = 5000;

  template <class V>
  void visit(V& v) {
    v.choice("backend", backend, {{"sim", CameraBackend::Sim}, {"aravis", CameraBackend::Aravis}});
    v("serial", serial);
    v("allow_discovery", allow_discovery);
    // A real camera is opened by numeric IP (no broadcast) unless a serial is given.
    if (backend == CameraBackend::Aravis && serial.empty()) v.required("address", address);
    else v("address", address);
    v("intrinsics", intrinsics);
    v("exposure_us", exposure_us, 1.0, 1e6);
    v("gain_db", gain_db, 0.0, 48.0);
    v.choice("trigger", trigger, {"software", "hardware", "free_run"});
    v("timeout_ms", timeout_ms, 1, 60000);
    v("view_pose", view_pose);
    v.choice("pixel_format", pixel_format, {"Mono8", "Mono16", "RGB8", "BGR8", "BayerRG8", "BayerGR8", "BayerGB8", "BayerBG8"});
    v("hardware_trigger_source", hardware_trigger_source);
    v("frame_rate_hz", frame_rate_hz, 0.0, 1000.0);
    v("packet_size", packet_size, 0, 16384);
    v("buffers", buffers, 2, 256);
    v("reconnect_min_ms", reconnect_min_ms, 10, 60000);
    v("reconnect_max_ms", reconnect_max_ms, 10, 600000);
  }
};

struct ScannerConfig {
  ScannerBackend backend = ScannerBackend::ScanControl;  // the simulated scanner only when the config says sim
  std::string address;          ///< numeric IPv4 of the scanCONTROL sensor
  int points_per_profile = 1280;
  double rate_hz = 300.0;
  double fan_angle_deg = 50.0;   ///< full opening angle of the laser fan in the L x-z plane
  double z_min_m = 0.20;         ///< measuring range along L z
  double z_max_m = 0.90;
  double baseline_m = 0.10;      ///< receiver offset along L y (triangulation base)
  int timeout_ms = 200;
  // scancontrol backend
  std::string profile_mode = "quarter";  ///< full | quarter | pure | container
  int container_profiles = 32;           ///< container mode: profiles (rows) per frame
  double scale_mm = 0.002;               ///< x_mm = (raw - 32768) * scale (2900-50: 0.002)
  double offset_mm = 95.0;               ///< z_mm = (raw - 32768) * scale + offset (2900-50: 95)
  double exposure_us = 100;              ///< shutter time, 1..40950
  double idle_us = 0;                    ///< idle time; 0: 1/rate_hz - exposure
  std::string trigger = "internal";      ///< internal | external (encoder or input)
  int buffers = 64;

  template <class V>
  void visit(V& v) {
    v.choice("backend", backend, {{"sim", ScannerBackend::Sim}, {"scancontrol", ScannerBackend::ScanControl}});
    v.choice("profile_mode", profile_mode, {"full", "quarter", "pure", "container"});
    v("container_profiles", container_profiles, 1, 4096);
    v("scale_mm", scale_mm, 1e-6, 1.0);
    v("offset_mm", offset_mm, -10000.0, 10000.0);
    v("exposure_us", exposure_us, 1.0, 40950.0);
    v("idle_us", idle_us, 0.0, 40950.0);
    v.choice("trigger", trigger, {"internal", "external"});
    v("buffers", buffers, 2, 1024);
    if (backend == ScannerBackend::ScanControl) v.required("address", address);
    else v("address", address);
    v("points_per_profile", points_per_profile, 16, 4096);
    v("rate_hz", rate_hz, 1.0, 10000.0);
    v("fan_angle_deg", fan_angle_deg, 1.0, 120.0);
    v("z_min_m", z_min_m, 0.0, 5.0);
    v("z_max_m", z_max_m, 0.01, 5.0);
    v("baseline_m", baseline_m, 0.0, 1.0);
    v("timeout_ms", timeout_ms, 1, 60000);
  }
  void validate() const {
    if (z_min_m >= z_max_m) throw ConfigError("scanner.z_min_m must be below scanner.z_max_m");
  }
};

/// Sensor behaviour of one material in the simulated scanner and camera.
struct MaterialConfig {
  double albedo = 0.08;          ///< diffuse reflectance seen by the camera
  double dropout = 0.02;         ///< base probability of no return
  double grazing_dropout = 0.5;  ///< extra dropout probability at grazing incidence
  double noise_scale = 1.0;      ///< multiplies the scanner range noise
  double pass_through = 0.0;     ///< probability that the laser passes through (transparent)
  double spurious = 0.0;         ///< probability of a spurious return (specular multi-path)

  template <class V>
  void visit(V& v) {
    v("albedo", albedo, 0.0, 1.0);
    v("dropout", dropout, 0.0, 1.0);
    v("grazing_dropout", grazing_dropout, 0.0, 1.0);
    v("noise_scale", noise_scale, 0.0, 100.0);
    v("pass_through", pass_through, 0.0, 1.0);
    v("spurious", spurious, 0.0, 1.0);
  }
};

/// Fault injection of a mock sensor (all off by default). Probabilities are per frame/profile.
struct SensorFaults {
  double timeout_probability = 0.0;
  double drop_probability = 0.0;       ///< a profile/frame is lost (counter/frame-id gap)
  double duplicate_probability = 0.0;  ///< the previous profile/frame is delivered again
  double corrupt_probability = 0.0;
  int disconnect_after = -1;           ///< disconnect after this many deliveries (-1: never)
  int reconnect_after_ms = 500;        ///< a disconnected device is back after this long
  double clock_jitter_us = 0.0;        ///< Gaussian jitter of the stamps

  template <class V>
  void visit(V& v) {
    v("timeout_probability", timeout_probability, 0.0, 1.0);
    v("drop_probability", drop_probability, 0.0, 1.0);
    v("duplicate_probability", duplicate_probability, 0.0, 1.0);
    v("corrupt_probability", corrupt_probability, 0.0, 1.0);
    v("disconnect_after", disconnect_after, -1, 100000000);
    v("reconnect_after_ms", reconnect_after_ms, 0, 600000);
    v("clock_jitter_us", clock_jitter_us, 0.0, 100000.0);
  }
};

/// What real scans and real bins have and our plain simulation leaves out (all off by
/// default; bench-accuracy's `realistic` experiment turns them on).
struct SimRealism {
  // The scanner.
  double mixed_pixels = 0.0;       ///< at a depth edge, probability that the spot returns a range between both surfaces
  double incidence_dropout = 0.0;  ///< extra dropout, times (incidence angle / 90 deg)^2
  double glint = 0.0;              ///< metal and glossy: saturation probability near the mirror direction to the receiver
  double glint_deg = 10.0;         ///< ... within this angle
  double dark_dropout = 0.0;       ///< extra random dropout on dark materials
  double wall_ghost = 0.0;         ///< a beam on a wall: probability that its mirror spot is measured instead (a ghost)
  double noise_exponent = 0.0;     ///< range noise grows as (z / mid-range)^exponent (triangulation: 2)
  double fan_edge_deg = 0.0;       ///< the receiver sees this much less than the fan at each end
  // The objects.
  bool shapes = false;             ///< chamfered pellets, cans with rims, lids and domes, open tubes, metal
  bool standing_quota = false;     ///< standing_fraction is each bin's share, not a per-object chance

  template <class V>
  void visit(V& v) {
    v("mixed_pixels", mixed_pixels, 0.0, 1.0);
    v("incidence_dropout", incidence_dropout, 0.0, 1.0);
    v("glint", glint, 0.0, 1.0);
    v("glint_deg", glint_deg, 0.0, 90.0);
    v("dark_dropout", dark_dropout, 0.0, 1.0);
    v("wall_ghost", wall_ghost, 0.0, 1.0);
    v("noise_exponent", noise_exponent, 0.0, 4.0);
    v("fan_edge_deg", fan_edge_deg, 0.0, 30.0);
    v("shapes", shapes);
    v("standing_quota", standing_quota);
  }
  /// The realistic experiment's settings.
  static SimRealism harsh() {
    SimRealism r;
    r.mixed_pixels = 0.5;
    r.incidence_dropout = 0.6;
    r.glint = 0.7;
    r.dark_dropout = 0.15;
    r.wall_ghost = 0.3;
    r.noise_exponent = 2.0;
    r.fan_edge_deg = 4.0;
    r.shapes = true;
    r.standing_quota = true;
    return r;
  }
};

/// What commissioning needs in the simulated cell: true frames that differ from the config's
/// (so that a calibration has something real to find; the config's frames are what the cell
/// believes, a calibration's overlay changes them and not the truth), a robot that is not
/// exactly where it says, and the calibration sphere on its post beside the bin.
struct SimCommissioning {
  bool true_frames = false;  ///< the sensors and the bin are at the poses below, not the config's
  PoseConfig T_E_L{{0.0, 0.0, 0.05}, {0, 0, 0}};
  PoseConfig T_E_C{{0.0, 0.10, 0.05}, {0, 0, 0}};
  PoseConfig T_B_bin{{0.65, 0.0, 0.0}, {0, 0, 0}};
  double robot_accuracy_m = 0.0;  ///< the flange is off its reported pose by a smooth seeded field of this sigma (per axis)
  bool sphere = false;            ///< the calibration sphere is in the cell
  std::array<double, 3> sphere_centre_m{0.60, -0.36, 0.10};  ///< its true centre in B
  double sphere_radius_m = 0.0125;
  double post_radius_m = 0.004;   ///< half the width of the square post under it, down to the table
  bool true_intrinsics = false;   ///< the camera renders with `intrinsics`, not camera.intrinsics
  IntrinsicsConfig intrinsics;
  bool board = false;             ///< the camera's chessboard lies on the table
  PoseConfig board_pose{{0.57, -0.05, 0.002}, {0, 0, 0}};  ///< its first inner corner in B (z up out of the board): on the bin's floor
  std::array<int, 2> board_corners{9, 6};  ///< inner corners along its x and y
  double board_square_m = 0.02;

  template <class V>
  void visit(V& v) {
    v("true_frames", true_frames);
    v("T_E_L", T_E_L);
    v("T_E_C", T_E_C);
    v("T_B_bin", T_B_bin);
    v("robot_accuracy_m", robot_accuracy_m, 0.0, 0.005);
    v("sphere", sphere);
    v("sphere_centre_m", sphere_centre_m, -10.0, 10.0);
    v("sphere_radius_m", sphere_radius_m, 0.002, 0.2);
    v("post_radius_m", post_radius_m, 0.0, 0.1);
    v("true_intrinsics", true_intrinsics);
    v("intrinsics", intrinsics);
    v("board", board);
    v("board_pose", board_pose);
    v("board_corners", board_corners, 2, 64);
    v("board_square_m", board_square_m, 0.001, 0.5);
  }
};

struct SimConfig {
  uint64_t seed = 1;
  int objects = 20;
  std::string mix = "pellets";  ///< pellets | general | mixed
  double standing_fraction = 0.2;
  double pellet_radius_m = 0.012;
  double pellet_length_m = 0.05;
  double big_pellet_fraction = 0.1;
  double range_noise_m = 0.0001;
  double outlier_fraction = 0.002;
  double camera_noise = 2.0;           ///< grey-level sigma
  double illumination_change = 0.0;   ///< relative brightness change between frames (sigma)
  double floor_albedo = 0.55;
  double wall_albedo = 0.45;
  MaterialConfig dark_matte{0.08, 0.03, 0.5, 1.0, 0.0, 0.0};
  MaterialConfig white_glossy{0.85, 0.05, 0.3, 3.0, 0.0, 0.01};
  MaterialConfig transparent{0.3, 0.05, 0.3, 2.0, 0.7, 0.005};
  MaterialConfig metal{0.6, 0.05, 0.3, 1.5, 0.0, 0.01};
  double grasp_position_tol_m = 0.006;   ///< cup centre to true surface
  double grasp_angle_tol_deg = 12.0;     ///< approach vs surface normal
  double nudge_probability = 0.15;       ///< neighbours touching a lifted object move
  bool lockstep = false;
  std::array<double, 3> tool_offset_error_m{0, 0, 0};  ///< true cup position minus the calibrated one, in T
  SensorFaults scanner_faults;
  SensorFaults camera_faults;
  SimRealism realism;
  SimCommissioning commissioning;

  template <class V>
  void visit(V& v) {
    v("seed", seed);
    v("objects", objects, 0, 200);
    v.choice("mix", mix, {"pellets", "general", "mixed"});
    v("standing_fraction", standing_fraction, 0.0, 1.0);
    v("pellet_radius_m", pellet_radius_m, 0.002, 0.2);
    v("pellet_length_m", pellet_length_m, 0.005, 0.5);
    v("big_pellet_fraction", big_pellet_fraction, 0.0, 1.0);
    v("range_noise_m", range_noise_m, 0.0, 0.01);
    v("outlier_fraction", outlier_fraction, 0.0, 0.9);
    v("camera_noise", camera_noise, 0.0, 50.0);
    v("illumination_change", illumination_change, 0.0, 0.5);
    v("floor_albedo", floor_albedo, 0.0, 1.0);
    v("wall_albedo", wall_albedo, 0.0, 1.0);
    v("dark_matte", dark_matte);
    v("white_glossy", white_glossy);
    v("transparent", transparent);
    v("metal", metal);
    v("grasp_position_tol_m", grasp_position_tol_m, 0.0005, 0.05);
    v("grasp_angle_tol_deg", grasp_angle_tol_deg, 0.5, 60.0);
    v("nudge_probability", nudge_probability, 0.0, 1.0);
    v("lockstep", lockstep);
    v("tool_offset_error_m", tool_offset_error_m, -0.05, 0.05);
    v("scanner_faults", scanner_faults);
    v("camera_faults", camera_faults);
    v("realism", realism);
    v("commissioning", commissioning);
  }
};

}  // namespace cell

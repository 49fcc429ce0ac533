#pragma once
// Config of the cell controller: gripper, pick motions, approachability, retries, journal.
#include <array>
#include <utility>
#include <string>

#include "common/config_types.h"

namespace cell {

struct GripperConfig {
  double rod_radius_m = 0.012;
  double rod_length_m = 0.25;
  double clearance_m = 0.003;        ///< extra radius in the approachability checks
  int vacuum_confirm_ms = 60;        ///< wait for the vacuum sensor after switching on
  template <class V>
  void visit(V& v) {
    v("rod_radius_m", rod_radius_m, 0.001, 0.2);
    v("rod_length_m", rod_length_m, 0.01, 2.0);
    v("clearance_m", clearance_m, 0.0, 0.05);
    v("vacuum_confirm_ms", vacuum_confirm_ms, 1, 10000);
  }
};

/// Each fresh full scan locates the bin from its floor, walls and rims: a bin that has moved
/// from bin.T_B_bin is reported, and beyond the hold limits nothing is picked from it.
struct BinCheckConfig {
  bool enabled = true;
  double warn_m = 0.002;    ///< a corner of its floor this far from where the config says: a warning
  double warn_deg = 0.3;
  double hold_m = 0.005;    ///< ... this far: the cell holds (pauses itself) before picking
  double hold_deg = 1.0;
  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("warn_m", warn_m, 0.0, 1.0);
    v("warn_deg", warn_deg, 0.0, 90.0);
    v("hold_m", hold_m, 0.0, 1.0);
    v("hold_deg", hold_deg, 0.0, 90.0);
  }
};

/// How a failed pick is retried (controller.retry_mode).
enum class RetryMode { Grid, Fixed };

struct ControllerConfig {
  double approach_distance_m = 0.06;   ///< start of the straight descent along the normal
  double press_depth_m = 0.002;        ///< the cup goes this far past the estimated surface
  double safe_height_m = 0.45;         ///< flange height above the bin floor between moves
  double max_tilt_deg = 45;            ///< approachability: largest tilt searched (cylinders)
  double max_face_tilt_deg = 10;       ///< for top faces (keeps the cup on the face)
  double tilt_step_deg = 5;
  /// Cylinders: the approach may also lean this far off the surface normal along the axis
  /// (the cup's compliance; keep it below what the cup tolerates), when no tilt about the
  /// axis is free.
  double max_off_normal_deg = 10;
  int max_retries = 2;                 ///< retries of a failed pick inside its uncertainty
  double retry_offset_m = 0.002;
  /// Retries: "grid" walks the correction grid inside the estimate's confidence ellipsoid
  /// (perception.uncertainty), most likely first; "fixed" uses retry_offset_m steps (deeper,
  /// then sideways), for estimates without a covariance or a known systematic miss.
  RetryMode retry_mode = RetryMode::Grid;
  int max_scans_without_pick = 2;      ///< stop when fresh scans keep finding nothing pickable
  int robot_timeout_ms = 5000;         ///< waiting for the robot link at start
  int motion_timeout_s = 60;
  /// A motion whose command and arm have both stood still this long (cell clock) short of its
  /// end has stalled: it ends as failed, with how far the arm is from the command.
  double stall_timeout_s = 3.0;
  std::string journal = "/var/lib/bincell/journal.jsonl";
  PoseConfig place_pose{{0.65, 0.42, 0.45}, {0, 0, 180}};  ///< flange pose T_B_E where parts are released
  /// On the way from the bin to the place, the held part and the rod keep this from the walls:
  /// the arm lifts until the part's lowest point is this far above the rim before it crosses.
  double transit_clearance_m = 0.02;
  /// A standing object picked by its top is taken at least this wide below it on the way out
  /// (a bottle is wider than its cap; the scan sees only the top).
  double standing_body_radius_m = 0.05;
  /// A lying cylinder picked is taken up to this much longer at each end where the scan did not
  /// see it end (something lies over its line there, or nothing was seen), on the way out.
  double hidden_end_max_m = 0.15;
  /// The camera looks for disturbed objects before a pick only when the next object is closer
  /// than this to one picked or pressed on since it last looked (their estimated hulls).
  double disturbance_gap_m = 0.03;
  /// The next pick is chosen (perception's candidates, approach search, reach) while the arm
  /// carries the last part to the place; false: after the place.
  bool plan_during_place = true;
  std::string control_socket = "/run/bincell/control.sock";  ///< Unix socket path ("" = none)
  BinCheckConfig bin_check;
  template <class V>
  void visit(V& v) {
    v("approach_distance_m", approach_distance_m, 0.005, 0.5);
    v("press_depth_m", press_depth_m, 0.0, 0.02);
    v("safe_height_m", safe_height_m, 0.05, 2.0);
    v("max_tilt_deg", max_tilt_deg, 0.0, 80.0);
    v("max_face_tilt_deg", max_face_tilt_deg, 0.0, 45.0);
    v("tilt_step_deg", tilt_step_deg, 0.5, 45.0);
    v("max_off_normal_deg", max_off_normal_deg, 0.0, 30.0);
    v("max_retries", max_retries, 0, 20);
    v("retry_offset_m", retry_offset_m, 0.0, 0.02);
    v.choice("retry_mode", retry_mode, {{"grid", RetryMode::Grid}, {"fixed", RetryMode::Fixed}});
    v("max_scans_without_pick", max_scans_without_pick, 1, 100);
    v("robot_timeout_ms", robot_timeout_ms, 100, 600000);
    v("motion_timeout_s", motion_timeout_s, 1, 3600);
    v("stall_timeout_s", stall_timeout_s, 0.1, 600.0);
    v("journal", journal);
    v("place_pose", place_pose);
    v("transit_clearance_m", transit_clearance_m, 0.0, 0.5);
    v("standing_body_radius_m", standing_body_radius_m, 0.0, 0.5);
    v("hidden_end_max_m", hidden_end_max_m, 0.0, 1.0);
    v("disturbance_gap_m", disturbance_gap_m, 0.0, 1.0);
    v("plan_during_place", plan_during_place);
    v("control_socket", control_socket);
    v("bin_check", bin_check);
  }
};

}  // namespace cell

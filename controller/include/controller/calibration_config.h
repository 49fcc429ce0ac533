#pragma once
// Config of commissioning (cell-calibrate): the calibration sphere and how the laser's hand-eye
// calibration is taken with it, and the checks of a verification.
#include <array>

#include "common/config_types.h"

namespace cell {

/// A ceramic sphere on a post in the cell: its certified radius and where it stands, roughly.
struct CalibrationSphereConfig {
  double radius_m = 0.0125;
  std::array<double, 3> centre_m{0.60, -0.36, 0.10};  ///< rough centre in B (within about 2 cm)
  template <class V>
  void visit(V& v) {
    v("radius_m", radius_m, 0.002, 0.2);
    v("centre_m", centre_m, -10.0, 10.0);
  }
};

/// The laser's sweeps over the sphere: views on rings of tilt around it, each a slow straight
/// sweep across the sphere, between them the flange above the sphere.
struct LaserCalibrationConfig {
  double standoff_m = 0.35;       ///< laser origin to the sphere's centre along the laser's z
  double max_tilt_deg = 30;       ///< the outer ring's tilt from straight down
  int azimuths = 4;               ///< views per tilted ring
  /// Tilted views see the sphere off the line's middle, this fraction of the way to the fan's
  /// end (the turn about the laser's own axis needs the lever).
  double line_offset = 0.6;
  double sweep_speed_mps = 0.05;
  double sweep_margin_m = 0.025;  ///< beyond the sphere's radius at each end of a sweep
  double move_speed_mps = 0.3;    ///< between sweeps
  double home_height_m = 0.50;    ///< flange above the sphere's centre between sweeps
  double max_condition = 1e4;     ///< a pose set whose normalised problem is worse is refused
  double reject_sigmas = 4.0;     ///< points farther off the sphere than this many sigma are outliers
  template <class V>
  void visit(V& v) {
    v("standoff_m", standoff_m, 0.05, 2.0);
    v("max_tilt_deg", max_tilt_deg, 0.0, 60.0);
    v("azimuths", azimuths, 2, 12);
    v("line_offset", line_offset, 0.0, 0.9);
    v("sweep_speed_mps", sweep_speed_mps, 0.001, 1.0);
    v("sweep_margin_m", sweep_margin_m, 0.0, 0.2);
    v("move_speed_mps", move_speed_mps, 0.01, 2.0);
    v("home_height_m", home_height_m, 0.05, 2.0);
    v("max_condition", max_condition, 10.0, 1e12);
    v("reject_sigmas", reject_sigmas, 2.0, 20.0);
  }
};

/// The camera's chessboard, lying still in the cell, and the views of it.
struct CameraCalibrationConfig {
  std::array<int, 2> corners{9, 6};   ///< inner corners along the board's x and y
  double square_m = 0.02;
  PoseConfig board_pose{{0.57, -0.05, 0.002}, {0, 0, 0}};  ///< roughly: the first inner corner in B, z out of the board (on the empty bin's floor)
  double distance_m = 0.55;           ///< camera to the board's middle (varied +-15 %)
  double max_tilt_deg = 40;           ///< the outer ring's tilt (the inner ring: half); steep views fix the focal length
  int azimuths = 8;                   ///< views on each tilted ring
  double move_speed_mps = 0.3;
  double max_rms_px = 1.0;            ///< an image whose corners reproject worse than this (and 3x the median) is left out
  int bootstrap = 200;                ///< solutions made again from perturbed images for T_E_C's 1-sigma (under 2: the corners' own only)
  template <class V>
  void visit(V& v) {
    v("corners", corners, 2, 64);
    v("square_m", square_m, 0.001, 0.5);
    v("board_pose", board_pose);
    v("distance_m", distance_m, 0.05, 3.0);
    v("max_tilt_deg", max_tilt_deg, 0.0, 60.0);
    v("azimuths", azimuths, 3, 24);
    v("move_speed_mps", move_speed_mps, 0.01, 2.0);
    v("max_rms_px", max_rms_px, 0.05, 20.0);
    v("bootstrap", bootstrap, 0, 1000);
  }
};

struct CalibrationConfig {
  CalibrationSphereConfig sphere;
  LaserCalibrationConfig laser;
  CameraCalibrationConfig camera;
  template <class V>
  void visit(V& v) {
    v("sphere", sphere);
    v("laser", laser);
    v("camera", camera);
  }
};

}  // namespace cell

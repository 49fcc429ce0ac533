#pragma once
// The scan sweep: a straight line of the flange over the bin, perpendicular to the laser line.
#include "common/config_types.h"
#include "common/geometry.h"
#include "perception/cloud.h"

namespace cell {

struct ScanConfig {
  double flange_height_m = 0.75;  ///< flange above the bin floor during the sweep
  double margin_m = 0.03;         ///< sweep beyond the inner width on each side
  double speed_mps = 0.09;        ///< sweep speed
  std::array<double, 3> abc_deg{0, 0, 180};  ///< flange orientation in the bin frame
  /// Orientation of the complementary sweep (sensor turned so the receiver looks from the
  /// other side) made before the bin is declared empty: it sees into the wall-side blind zone.
  std::array<double, 3> complementary_abc_deg{180, 0, 180};

  template <class V>
  void visit(V& v) {
    v("flange_height_m", flange_height_m, 0.1, 3.0);
    v("margin_m", margin_m, 0.0, 0.5);
    v("speed_mps", speed_mps, 0.001, 2.0);
    v("abc_deg", abc_deg, -360.0, 360.0);
    v("complementary_abc_deg", complementary_abc_deg, -360.0, 360.0);
  }
};

struct ScanSweep {
  Pose start;  ///< T_B_E at the start
  Pose end;    ///< T_B_E at the end
  double duration_s = 0;
  /// Flange pose at time t [s] after the start (constant speed; the motion module adds ramps).
  Pose at(double t_s) const;
};

/// The sweep along bin y across the whole inner width (the laser line runs along bin x).
ScanSweep planSweep(const BinGeometry& bin, const ScanConfig& scan, bool complementary = false);

/// The part of `full` over bin y from `y0` to `y1` (clipped to the full sweep): the same line,
/// orientation and speed.
ScanSweep partialSweep(const ScanSweep& full, const BinGeometry& bin, double y0, double y1);

/// The same sweep in the direction that makes the way from `from` to its start plus the way from
/// its end to `next` the shorter (the scanner sees the same either way; the rows of a scan are
/// placed by where they are, not by when).
ScanSweep nearerWay(const ScanSweep& sweep, const Eigen::Vector3d& from, const Eigen::Vector3d& next);

/// The bin y interval [y0, y1] over the rows (of `row_m`) of the inner footprint where less
/// than `min_seen` of the row's cells hold a point (at any height): where the walls hid the
/// floor from the sweep's side. y0 > y1 when every row was seen.
std::array<double, 2> unseenRows(const perception::OrganizedCloud& cloud, const BinGeometry& bin, double row_m = 0.005,
                                 double min_seen = 0.99);

}  // namespace cell

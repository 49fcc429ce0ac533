#pragma once
// The bin located from its own scan: the floor (a plane under the pile), the inner faces of the
// two walls the laser's fan sees (across the line) and the rims of the two it sweeps over (their
// inner and outer edges), fitted robustly around where the config says the bin is. Gives the
// bin's pose and inner size, and how far it lies from the config's.
#include <array>
#include <string>

#include "common/config_types.h"
#include "common/geometry.h"
#include "perception/cloud.h"

namespace cell::perception {

struct BinLocation {
  bool ok = false;
  std::string reason;                     ///< why not, when !ok
  Pose T_B_bin = Pose::Identity();        ///< the bin as found
  std::array<double, 2> inner_size_m{0, 0};
  double moved_m = 0;                     ///< from the nominal: the largest displacement of a point of its floor rectangle
  double moved_deg = 0;                   ///< ... and the rotation angle
  int floor_points = 0, wall_points = 0, rim_points = 0;
  double floor_rms_m = 0, wall_rms_m = 0;
};

struct BinLocateOptions {
  double search_m = 0.02;       ///< how far from the nominal surfaces points are looked for
  int iterations = 3;           ///< refits around the last estimate (the small-angle terms)
  int min_points = 200;         ///< per surface
};

/// Locate the bin in `cloud` (frame B) around `nominal`. Wall thickness and height are taken as
/// configured. Refuses (ok false, the reason) when a surface has too few points.
BinLocation locateBin(const OrganizedCloud& cloud, const BinGeometry& nominal, const BinLocateOptions& o = {});

}  // namespace cell::perception

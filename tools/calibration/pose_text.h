#pragma once
// How the commissioning procedures write a pose: as the config writes it, {xyz_m, abc_deg}
// (KUKA A, B, C), in their JSON reports and in the YAML fragments the strict loader reads.
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "common/geometry.h"

namespace cell::calib {

inline nlohmann::json poseJson(const Pose& p) {
  const KukaPose k = kukaFromPose(p);
  return {{"xyz_m", {k.x_mm * 1e-3, k.y_mm * 1e-3, k.z_mm * 1e-3}}, {"abc_deg", {k.a_deg, k.b_deg, k.c_deg}}};
}

/// A YAML flow map for a fragment, at full precision: {xyz_m: [x, y, z], abc_deg: [a, b, c]}.
inline std::string poseYaml(const Pose& p) {
  const KukaPose k = kukaFromPose(p);
  std::ostringstream y;
  y.precision(10);
  y << "{xyz_m: [" << k.x_mm * 1e-3 << ", " << k.y_mm * 1e-3 << ", " << k.z_mm * 1e-3 << "], abc_deg: [" << k.a_deg << ", " << k.b_deg
    << ", " << k.c_deg << "]}";
  return y.str();
}

}  // namespace cell::calib

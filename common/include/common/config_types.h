#pragma once
// Config building blocks shared by every module's config struct.
//
// Each module owns one struct with defaults and a `visit(V& v)` member that names its keys:
//   v("key", field)                   optional, keeps the default when absent
//   v("key", field, lo, hi)           optional numeric with an allowed range [lo, hi]
//   v.required("key", field[, lo, hi]) must be present
//   v.choice("key", string_field, {"a", "b"})
//   v.choice("key", enum_field, {{"a", E::A}, {"b", E::B}})
// Nested structs with their own visit() are visited recursively. The one YAML loader
// (controller/config_loader) turns this schema into strict parsing: unknown keys, missing
// required keys, wrong types and out-of-range values are errors naming file, line and key path.
#include <array>
#include <string>

#include "common/geometry.h"

namespace cell {

/// A rigid transform in config form: translation [m] and KUKA angles A, B, C [deg].
struct PoseConfig {
  std::array<double, 3> xyz_m{0, 0, 0};
  std::array<double, 3> abc_deg{0, 0, 0};

  Pose pose() const {
    return poseFromXyzAbc({xyz_m[0], xyz_m[1], xyz_m[2]}, {abc_deg[0], abc_deg[1], abc_deg[2]});
  }
  static PoseConfig of(const Pose& p) {
    const Eigen::Vector3d t = p.translation();
    const Eigen::Vector3d abc = abcFromRotation(p.linear()) * (180.0 / kPi);
    return {{t.x(), t.y(), t.z()}, {abc.x(), abc.y(), abc.z()}};
  }
  template <class V>
  void visit(V& v) {
    v("xyz_m", xyz_m, -10.0, 10.0);
    v("abc_deg", abc_deg, -360.0, 360.0);
  }
};

}  // namespace cell

#include <stdexcept>

namespace cell {

/// A configuration error. what() names the origin (file:line:column or the --set argument),
/// the key path and, where one applies, the allowed range.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The bin: frame `bin` has its origin at the centre of the inner floor, z up, x along the
/// inner length. Walls are boxes of the given thickness around the inner rectangle.
struct BinGeometry {
  PoseConfig T_B_bin{{0.65, 0.0, 0.0}, {0, 0, 0}};
  std::array<double, 2> inner_size_m{0.60, 0.40};  ///< inner length (x), width (y)
  double wall_height_m = 0.25;
  double wall_thickness_m = 0.012;

  template <class V>
  void visit(V& v) {
    v("T_B_bin", T_B_bin);
    v("inner_size_m", inner_size_m, 0.05, 3.0);
    v("wall_height_m", wall_height_m, 0.01, 2.0);
    v("wall_thickness_m", wall_thickness_m, 0.001, 0.2);
  }
};

/// Hand-eye calibrations: laser, camera and tool frames on the flange E.
struct FramesConfig {
  PoseConfig T_E_L{{0.0, 0.0, 0.05}, {0, 0, 0}};
  PoseConfig T_E_C{{0.0, 0.10, 0.05}, {0, 0, 0}};
  PoseConfig T_E_T{{0.0, 0.0, 0.25}, {0, 0, 0}};

  template <class V>
  void visit(V& v) {
    v("T_E_L", T_E_L);
    v("T_E_C", T_E_C);
    v("T_E_T", T_E_T);
  }
};

}  // namespace cell

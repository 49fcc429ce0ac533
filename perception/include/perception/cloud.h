#pragma once
// Point cloud types of the perception module: plain Eigen at the boundary, no PCL.
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace cell::perception {

/// An organized cloud in the base frame B [m]: rows = profiles, cols = points of a profile.
/// Invalid points are NaN.
struct OrganizedCloud {
  int rows = 0;
  int cols = 0;
  std::vector<Eigen::Vector3f> xyz;
  std::vector<uint16_t> intensity;

  void resize(int r, int c) {
    rows = r;
    cols = c;
    xyz.assign(static_cast<std::size_t>(r) * c,
               Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
    intensity.assign(static_cast<std::size_t>(r) * c, 0);
  }
  bool valid(std::size_t i) const { return !std::isnan(xyz[i].x()); }
  std::size_t validCount() const {
    std::size_t n = 0;
    for (std::size_t i = 0; i < xyz.size(); ++i) n += valid(i) ? 1 : 0;
    return n;
  }
};

/// An unorganized cloud with optional per-point normals and curvature.
struct Cloud {
  std::vector<Eigen::Vector3f> xyz;
  std::vector<Eigen::Vector3f> normals;  ///< empty, or one unit normal per point
  std::vector<float> curvature;          ///< empty, or one PCA surface variation per point
  std::size_t size() const { return xyz.size(); }
};

}  // namespace cell::perception

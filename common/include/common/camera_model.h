#pragma once
// Pinhole camera with the OpenCV distortion model (k1, k2, p1, p2, k3), frame C:
// x right, y down, z along the optical axis, metres. Pixels: u right, v down, origin at the
// centre of the top-left pixel.
#include <Eigen/Core>
#include <optional>

namespace cell {

struct CameraIntrinsics {
  int width = 2448;
  int height = 2048;
  double fx = 2400, fy = 2400, cx = 1223.5, cy = 1023.5;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
};

class CameraModel {
 public:
  explicit CameraModel(const CameraIntrinsics& k) : k_(k) {}
  const CameraIntrinsics& intrinsics() const { return k_; }

  /// Point in C [m] -> pixel. Empty when the point is behind the camera (z <= 0).
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& p_C) const;
  /// Pixel -> viewing ray in C as (x/z, y/z, 1), undistorted iteratively.
  Eigen::Vector3d backProject(const Eigen::Vector2d& uv) const;
  /// True when the pixel lies inside the image.
  bool inImage(const Eigen::Vector2d& uv) const {
    return uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < k_.width - 0.5 && uv.y() < k_.height - 0.5;
  }

  /// Normalised undistorted image coordinates -> distorted normalised coordinates.
  Eigen::Vector2d distort(const Eigen::Vector2d& xy) const;

 private:
  CameraIntrinsics k_;
};

}  // namespace cell

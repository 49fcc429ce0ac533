#include "common/camera_model.h"

#include <Eigen/LU>

namespace cell {

Eigen::Vector2d CameraModel::distort(const Eigen::Vector2d& xy) const {
  // OpenCV model: radial (k1, k2, k3) and tangential (p1, p2) terms on normalised coordinates.
  const double x = xy.x();
  const double y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k_.k1 + r2 * (k_.k2 + r2 * k_.k3));
  const double xd = x * radial + 2.0 * k_.p1 * x * y + k_.p2 * (r2 + 2.0 * x * x);
  const double yd = y * radial + k_.p1 * (r2 + 2.0 * y * y) + 2.0 * k_.p2 * x * y;
  return {xd, yd};
}

std::optional<Eigen::Vector2d> CameraModel::project(const Eigen::Vector3d& p_C) const {
  if (p_C.z() <= 1e-9) return std::nullopt;
  const Eigen::Vector2d d = distort(p_C.head<2>() / p_C.z());
  return Eigen::Vector2d(k_.fx * d.x() + k_.cx, k_.fy * d.y() + k_.cy);
}

Eigen::Vector3d CameraModel::backProject(const Eigen::Vector2d& uv) const {
  const Eigen::Vector2d d((uv.x() - k_.cx) / k_.fx, (uv.y() - k_.cy) / k_.fy);
  // Gauss-Newton on distort(x) = d with the numerical Jacobian; converges in a few steps for
  // the distortion magnitudes of machine-vision lenses.
  Eigen::Vector2d x = d;
  for (int it = 0; it < 20; ++it) {
    const Eigen::Vector2d r = distort(x) - d;
    if (r.squaredNorm() < 1e-24) break;
    constexpr double h = 1e-7;
    Eigen::Matrix2d j;
    j.col(0) = (distort(x + Eigen::Vector2d(h, 0)) - distort(x)) / h;
    j.col(1) = (distort(x + Eigen::Vector2d(0, h)) - distort(x)) / h;
    x -= j.partialPivLu().solve(r);
  }
  return {x.x(), x.y(), 1.0};
}

}  // namespace cell

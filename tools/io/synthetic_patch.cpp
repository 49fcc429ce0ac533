#include "io/synthetic_patch.h"

#include <algorithm>
#include <cmath>

#include "common/geometry.h"
#include "common/stats.h"
#include "perception/preprocess.h"

namespace cell::io {

double median(std::vector<double> v) { return cell::median(std::move(v)); }

// A sleeping pellet patch as the scanner sees it from above: the visible half-surface
// (+-70 deg about up) with Gaussian noise, plus a fraction of uniform outliers in the box
// around it. Normals come from the points (PCA), as in the pipeline.
perception::Cloud pelletPatch(Rng& rng, int total, double outlier_fraction, double noise_m, TruePellet& truth,
                              double radius, double length) {
  truth.radius = radius;
  truth.length = length;
  const double yaw = rng.uniform(-kPi, kPi);
  const double tilt = rng.uniform(-0.2, 0.2);
  truth.axis = Eigen::Vector3d(std::cos(yaw) * std::cos(tilt), std::sin(yaw) * std::cos(tilt), std::sin(tilt));
  truth.centre = Eigen::Vector3d(0.65 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), radius);
  truth.up = (Eigen::Vector3d::UnitZ() - truth.axis.z() * truth.axis).normalized();
  const Eigen::Vector3d side = truth.axis.cross(truth.up);
  const int n_out = static_cast<int>(std::lround(outlier_fraction * total));
  perception::Cloud c;
  for (int i = 0; i < total - n_out; ++i) {
    const double t = rng.uniform(-truth.length / 2, truth.length / 2);
    const double phi = rng.uniform(-deg2rad(70), deg2rad(70));
    const Eigen::Vector3d radial = std::cos(phi) * truth.up + std::sin(phi) * side;
    const Eigen::Vector3d p = truth.centre + t * truth.axis + (truth.radius + rng.normal(0, noise_m)) * radial;
    c.xyz.push_back(p.cast<float>());
  }
  Eigen::Vector3d lo = truth.centre - Eigen::Vector3d::Constant(0.035), hi = truth.centre + Eigen::Vector3d::Constant(0.035);
  lo.z() = truth.centre.z() - 0.005;
  hi.z() = truth.centre.z() + truth.radius + 0.015;
  for (int i = 0; i < n_out; ++i) {
    c.xyz.emplace_back(static_cast<float>(rng.uniform(lo.x(), hi.x())), static_cast<float>(rng.uniform(lo.y(), hi.y())),
                       static_cast<float>(rng.uniform(lo.z(), hi.z())));
  }
  perception::estimateNormals(c, 0.003, (truth.centre + Eigen::Vector3d(0, 0, 1)).cast<float>());
  // Points whose neighbourhood was too sparse for a normal: give them a random one.
  for (auto& n : c.normals)
    if (std::isnan(n.x())) n = Eigen::Vector3f(static_cast<float>(rng.normal()), static_cast<float>(rng.normal()), static_cast<float>(rng.normal())).normalized();
  return c;
}

FitErrors fitErrors(const std::optional<perception::CylinderFit>& f, const TruePellet& t) {
  FitErrors e;
  if (!f) return e;
  e.centroid_mm = (f->centroid - t.surfaceCentroid()).norm() * 1e3;
  e.axis_deg = rad2deg(std::acos(std::min(1.0, std::abs(f->axis.dot(t.axis)))));
  e.radius_mm = std::abs(f->radius - t.radius) * 1e3;
  return e;
}

}  // namespace cell::io

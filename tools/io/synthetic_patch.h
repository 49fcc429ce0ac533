#pragma once
// Seeded synthetic patches of a sleeping pellet as the scanner sees it from above, with a
// fraction of uniform outliers, for the estimator benchmarks.
#include "common/rng.h"
#include "perception/cloud.h"
#include "perception/cylinder.h"

namespace cell::io {

struct TruePellet {
  Eigen::Vector3d centre{0, 0, 0}, axis{1, 0, 0}, up{0, 0, 1};
  double radius = 0.012, length = 0.05;
  Eigen::Vector3d surfaceCentroid() const { return centre + radius * up; }
};

/// `total` points: the visible half-surface (+-70 deg about up) with Gaussian noise and a
/// fraction of outliers in the box around it. Normals are estimated from the points (PCA).
perception::Cloud pelletPatch(Rng& rng, int total, double outlier_fraction, double noise_m, TruePellet& truth,
                              double radius = 0.012, double length = 0.05);

struct FitErrors {
  double centroid_mm = 1e3, axis_deg = 90, radius_mm = 1e3;
};
/// Errors of a fit against the truth (the worst values when there is no fit).
FitErrors fitErrors(const std::optional<perception::CylinderFit>& f, const TruePellet& t);

double median(std::vector<double> v);

}  // namespace cell::io

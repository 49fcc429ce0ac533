// The pose uncertainty model: chi-square quantiles, ellipsoid geometry, the correction grid's
// order, and the first-order propagation against a Monte Carlo through the real estimator.
#include <catch2/catch.hpp>
#include <random>

#include "io/synthetic_patch.h"
#include "perception/config.h"
#include "perception/cylinder.h"
#include "perception/uncertainty.h"

using namespace cell;
using namespace cell::perception;

TEST_CASE("Chi-square quantiles for three degrees of freedom") {
  CHECK(chiSquare3Quantile(0.95) == Approx(7.8147).margin(1e-3));
  CHECK(chiSquare3Quantile(0.99) == Approx(11.3449).margin(1e-3));
  CHECK(chiSquare3Quantile(0.5) == Approx(2.3660).margin(1e-3));
}

TEST_CASE("Confidence ellipsoid: principal axes, semi-axes and the boundary") {
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  cov.diagonal() << 1e-6, 4e-6, 0.25e-6;  // sd 1, 2, 0.5 mm
  const Ellipsoid e = confidenceEllipsoid({0.5, 0, 0.1}, cov, 0.95);
  const double k = std::sqrt(chiSquare3Quantile(0.95));
  CHECK(e.semi_axes_m[0] == Approx(2e-3 * k));
  CHECK(e.semi_axes_m[1] == Approx(1e-3 * k));
  CHECK(e.semi_axes_m[2] == Approx(0.5e-3 * k));
  CHECK(std::abs(e.axes.col(0).dot(Eigen::Vector3d::UnitY())) == Approx(1.0));
  CHECK(std::abs(e.axes.col(2).dot(Eigen::Vector3d::UnitZ())) == Approx(1.0));
  CHECK(e.axes.determinant() == Approx(1.0));
  for (int a = 0; a < 3; ++a) {
    CHECK(e.contains(e.centre + 0.99 * e.semi_axes_m[a] * e.axes.col(a)));
    CHECK_FALSE(e.contains(e.centre + 1.01 * e.semi_axes_m[a] * e.axes.col(a)));
  }
  // A rotated covariance has the same semi-axes, rotated axes.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Ellipsoid er = confidenceEllipsoid(Eigen::Vector3d::Zero(), R * cov * R.transpose(), 0.95);
  CHECK(er.semi_axes_m.isApprox(e.semi_axes_m, 1e-9));
  CHECK(std::abs(er.axes.col(0).dot(R * Eigen::Vector3d::UnitY())) == Approx(1.0));
}

TEST_CASE("Correction grid: inside the ellipsoid and ordered by likelihood without the centre") {
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  cov.diagonal() << 0.81e-6, 0.81e-6, 0.25e-6;
  const Ellipsoid e = confidenceEllipsoid(Eigen::Vector3d::Zero(), cov, 0.95);
  const auto grid = correctionGrid(e, cov, 0.00075, 1000);
  REQUIRE(grid.size() > 20);
  const Eigen::Matrix3d info = cov.inverse();
  double prev = 0;
  for (const auto& x : grid) {
    CHECK(x.norm() > 1e-9);  // the centre was the first attempt
    const double m2 = x.dot(info * x);
    CHECK(m2 >= prev - 1e-9);
    CHECK(e.contains(x));
    prev = m2;
  }
  // The most likely corrections are single steps along the two wide axes.
  for (int i = 0; i < 4; ++i) CHECK(std::abs(grid[static_cast<std::size_t>(i)].z()) < 1e-12);
  CHECK(grid[0].norm() == Approx(0.00075));
  // Bounded by the configured count, keeping the most likely.
  const auto few = correctionGrid(e, cov, 0.00075, 6);
  REQUIRE(few.size() == 6);
  for (int i = 0; i < 6; ++i) CHECK(few[static_cast<std::size_t>(i)].isApprox(grid[static_cast<std::size_t>(i)]));
}

TEST_CASE("Analytic covariance agrees with a Monte Carlo through the MSAC fit on synthetic patches") {
  UncertaintyConfig uc;
  uc.profile_spacing_m = 0;  // the synthetic patch has no profile structure to resample
  uc.point_pitch_m = 0;
  ScanGeometry geo;
  geo.T_B_E_start = poseFromXyzAbc({0.65, -0.1, 0.85}, {0, 0, 180});
  geo.direction = {0, 1, 0};
  geo.T_E_L = poseFromXyzAbc({0, 0, 0.05}, {0, 0, 0});
  EstimatorConfig ec;
  const auto est = makeEstimator(ec);
  Rng rng(3);
  io::TruePellet truth;
  Cloud patch = io::pelletPatch(rng, 1500, 0.0, 0.0, truth);
  // Put the pellet in the bin, below the sweep.
  const Eigen::Vector3f shift(0.65f, 0.0f, 0.0f);
  for (auto& p : patch.xyz) p += shift;
  const auto base_fit = est->fit(patch);
  REQUIRE(base_fit);
  const Eigen::Matrix3d R = geo.T_B_E_start.linear();
  std::mt19937_64 g(5);
  std::normal_distribution<double> N(0, 1);
  std::vector<Eigen::Vector3d> centroids;
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d dt(N(g) * uc.scanner_translation_sigma_m, N(g) * uc.scanner_translation_sigma_m, N(g) * uc.scanner_translation_sigma_m);
    const double sr = deg2rad(uc.scanner_rotation_sigma_deg);
    const Eigen::Vector3d dth(N(g) * sr, N(g) * sr, N(g) * sr);
    const Eigen::Vector3d rep(N(g) * uc.repeatability_m, N(g) * uc.repeatability_m, N(g) * uc.repeatability_m);
    Cloud c = patch;
    for (std::size_t i = 0; i < c.xyz.size(); ++i) {
      const Eigen::Vector3d p = c.xyz[i].cast<double>();
      const Eigen::Vector3d f = geo.flangeAt(p);
      const Eigen::Vector3d beam = (p - (f + R * geo.T_E_L.translation())).normalized();
      const Eigen::Vector3d q = p + R * dt + (R * dth).cross(p - f) + rep + N(g) * uc.range_sigma_m * beam;
      c.xyz[i] = q.cast<float>();
    }
    const auto fit = est->fit(c);
    if (fit) centroids.push_back(fit->centroid);
  }
  REQUIRE(centroids.size() > 280);
  const Gaussian3 mc = sampleGaussian(centroids);
  const auto an = analyticUncertainty(base_fit->centroid, base_fit->approach_normal, static_cast<int>(base_fit->inliers.size()),
                                      0.005, geo, uc);
  const double rel = (mc.cov - an.centroid_cov).norm() / an.centroid_cov.norm();
  CHECK(rel < 0.25);
  for (int a = 0; a < 3; ++a) CHECK(std::sqrt(mc.cov(a, a)) == Approx(std::sqrt(an.centroid_cov(a, a))).epsilon(0.2));
}

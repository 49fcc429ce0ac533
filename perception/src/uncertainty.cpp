#include "perception/uncertainty.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace cell::perception {
namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Centroid covariance of a rigid calibration error (translation sigma_t, rotation sigma_r,
// isotropic in the sensor's mount frame, rotation R of that frame in B) about `pivot`.
Eigen::Matrix3d calibrationCov(const Eigen::Matrix3d& R, const Eigen::Vector3d& lever, double sigma_t, double sigma_r) {
  // dc = R dt - [lever]x R dth
  Eigen::Matrix<double, 3, 6> J;
  J.leftCols<3>() = R;
  J.rightCols<3>() = -skew(lever) * R;
  Eigen::Matrix<double, 6, 6> S = Eigen::Matrix<double, 6, 6>::Zero();
  S.topLeftCorner<3, 3>().diagonal().setConstant(sigma_t * sigma_t);
  S.bottomRightCorner<3, 3>().diagonal().setConstant(sigma_r * sigma_r);
  return J * S * J.transpose();
}

}  // namespace

Eigen::Vector3d ScanGeometry::flangeAt(const Eigen::Vector3d& p) const {
  // The laser plane of L contains the flange-relative laser origin; it sweeps along
  // `direction`. The plane crosses p when the scanner's origin has the same coordinate
  // along the sweep direction as p.
  const Eigen::Vector3d f0 = T_B_E_start.translation();
  const Eigen::Vector3d l0 = (T_B_E_start * T_E_L).translation();
  const double s = (p - l0).dot(direction);
  return f0 + s * direction;
}

PoseUncertainty analyticUncertainty(const Eigen::Vector3d& c, const Eigen::Vector3d& normal, int inliers, double spread_m,
                                    const ScanGeometry& scan, const UncertaintyConfig& cfg, const Pose* T_B_C, double radius_m,
                                    const Eigen::Vector3d& axis) {
  PoseUncertainty u;
  const int n = std::max(1, inliers);
  const Eigen::Vector3d nn = normal.normalized();
  const Eigen::Matrix3d R = scan.T_B_E_start.linear();
  const Eigen::Vector3d f_c = scan.flangeAt(c);
  // Range noise along the beam (from the scanner at that moment to the centroid).
  const Eigen::Vector3d sensor = f_c + R * scan.T_E_L.translation();
  const Eigen::Vector3d d = (c - sensor).normalized();
  u.centroid_cov += (cfg.range_sigma_m * cfg.range_sigma_m / n) * d * d.transpose();
  // Scanner calibration about the flange.
  u.centroid_cov += calibrationCov(R, c - f_c, cfg.scanner_translation_sigma_m, deg2rad(cfg.scanner_rotation_sigma_deg));
  // Robot repeatability.
  u.centroid_cov += cfg.repeatability_m * cfg.repeatability_m * Eigen::Matrix3d::Identity();
  // Sampling of the patch ends in the surface plane.
  const Eigen::Matrix3d tangent = Eigen::Matrix3d::Identity() - nn * nn.transpose();
  const double samp = (cfg.profile_spacing_m * cfg.profile_spacing_m + cfg.point_pitch_m * cfg.point_pitch_m) / 24.0;
  u.centroid_cov += samp * tangent;
  if (T_B_C) {
    // The centre from the image: the camera calibration about the camera, in the plane.
    const Eigen::Matrix3d Rc = T_B_C->linear();
    const Eigen::Matrix3d cam = calibrationCov(Rc, c - T_B_C->translation(), cfg.camera_translation_sigma_m,
                                               deg2rad(cfg.camera_rotation_sigma_deg));
    u.centroid_cov += tangent * cam * tangent;
  }
  const double th = deg2rad(cfg.scanner_rotation_sigma_deg);
  const double s2 = std::max(1e-8, spread_m * spread_m);
  u.normal_cov = (th * th + cfg.range_sigma_m * cfg.range_sigma_m / (n * s2)) * tangent;
  if (radius_m > 0 && axis.norm() > 0) {
    const Eigen::Vector3d across = axis.normalized().cross(nn).normalized();
    const double step = std::max(cfg.profile_spacing_m, cfg.point_pitch_m);
    u.normal_cov += step * step / (24.0 * radius_m * radius_m) * across * across.transpose();
  }
  return u;
}

Gaussian3 sampleGaussian(const std::vector<Eigen::Vector3d>& s) {
  Gaussian3 g;
  g.n = static_cast<int>(s.size());
  if (s.empty()) return g;
  for (const auto& x : s) g.mean += x;
  g.mean /= static_cast<double>(s.size());
  if (s.size() < 2) return g;
  for (const auto& x : s) g.cov += (x - g.mean) * (x - g.mean).transpose();
  g.cov /= static_cast<double>(s.size() - 1);
  return g;
}

double chiSquare3Quantile(double level) {
  // CDF of chi-square with 3 dof: erf(sqrt(x/2)) - sqrt(2x/pi) exp(-x/2). Bisection.
  auto cdf = [](double x) { return std::erf(std::sqrt(x / 2)) - std::sqrt(2 * x / kPi) * std::exp(-x / 2); };
  double lo = 0, hi = 100;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < level ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

double Ellipsoid::mahalanobis2(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d y = axes.transpose() * (x - centre);
  const double chi2 = chiSquare3Quantile(level);
  double m = 0;
  for (int k = 0; k < 3; ++k) {
    const double var = semi_axes_m[k] * semi_axes_m[k] / chi2;
    m += y[k] * y[k] / std::max(var, 1e-30);
  }
  return m;
}

bool Ellipsoid::contains(const Eigen::Vector3d& x) const { return mahalanobis2(x) <= chiSquare3Quantile(level); }

Ellipsoid confidenceEllipsoid(const Eigen::Vector3d& centre, const Eigen::Matrix3d& cov, double level) {
  Ellipsoid e;
  e.centre = centre;
  e.level = level;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (cov + cov.transpose()));
  const double chi2 = chiSquare3Quantile(level);
  // Descending order of variance.
  for (int k = 0; k < 3; ++k) {
    e.axes.col(k) = es.eigenvectors().col(2 - k);
    e.semi_axes_m[k] = std::sqrt(chi2 * std::max(0.0, es.eigenvalues()[2 - k]));
  }
  if (e.axes.determinant() < 0) e.axes.col(2) = -e.axes.col(2);
  return e;
}

std::vector<Eigen::Vector3d> correctionGrid(const Ellipsoid& e, const Eigen::Matrix3d& cov, double step, int max_points) {
  struct P {
    Eigen::Vector3d x;
    double m2;
    int order;
  };
  std::vector<P> pts;
  int steps[3];
  for (int k = 0; k < 3; ++k) steps[k] = static_cast<int>(std::floor(e.semi_axes_m[k] / step + 1e-9));
  const Eigen::Matrix3d info = (0.5 * (cov + cov.transpose())).ldlt().solve(Eigen::Matrix3d::Identity());
  const double chi2 = chiSquare3Quantile(e.level);
  int order = 0;
  for (int a = -steps[0]; a <= steps[0]; ++a)
    for (int b = -steps[1]; b <= steps[1]; ++b)
      for (int c = -steps[2]; c <= steps[2]; ++c) {
        ++order;
        if (a == 0 && b == 0 && c == 0) continue;
        const Eigen::Vector3d x = step * (a * e.axes.col(0) + b * e.axes.col(1) + c * e.axes.col(2));
        const double m2 = x.dot(info * x);
        if (m2 <= chi2 + 1e-12) pts.push_back({x, m2, order});
      }
  std::stable_sort(pts.begin(), pts.end(), [](const P& p, const P& q) {
    if (std::abs(p.m2 - q.m2) > 1e-12) return p.m2 < q.m2;
    return p.order < q.order;
  });
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < pts.size() && static_cast<int>(i) < max_points; ++i) out.push_back(pts[i].x);
  return out;
}

}  // namespace cell::perception

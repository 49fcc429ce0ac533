#include "perception/bin_locate.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <vector>

namespace cell::perception {

namespace {

/// value = c0 + c1 u + c2 v, robustly: started at the values' mode (the surface is the densest
/// layer; objects in front of it are scattered), then Tukey-weighted least squares.
struct LinearFit {
  Eigen::Vector3d c{0, 0, 0};
  double rms = 0;
  int inliers = 0;
};

bool robustLinear(const std::vector<Eigen::Vector3d>& all, int min_points, LinearFit& out) {
  if (static_cast<int>(all.size()) < min_points) return false;
  // Three numbers from a surface: an even spread of 20,000 of its points is plenty.
  constexpr std::size_t kEnough = 20000;
  std::vector<Eigen::Vector3d> spread;
  if (all.size() > 2 * kEnough) {
    const std::size_t step = all.size() / kEnough;
    spread.reserve(all.size() / step + 1);
    for (std::size_t i = 0; i < all.size(); i += step) spread.push_back(all[i]);
  }
  const std::vector<Eigen::Vector3d>& s = spread.empty() ? all : spread;
  double lo = s[0].z(), hi = s[0].z();
  for (const auto& q : s) {
    lo = std::min(lo, q.z());
    hi = std::max(hi, q.z());
  }
  constexpr double kBin = 0.0005;
  const int bins = std::max(1, static_cast<int>((hi - lo) / kBin) + 1);
  std::vector<int> hist(static_cast<std::size_t>(bins), 0);
  for (const auto& q : s) ++hist[static_cast<std::size_t>(std::min(bins - 1, static_cast<int>((q.z() - lo) / kBin)))];
  // The densest 1.5 mm (three bins).
  int best = 0, best_n = -1;
  for (int b = 0; b < bins; ++b) {
    const int n = hist[static_cast<std::size_t>(b)] + (b > 0 ? hist[static_cast<std::size_t>(b - 1)] : 0) +
                  (b + 1 < bins ? hist[static_cast<std::size_t>(b + 1)] : 0);
    if (n > best_n) {
      best_n = n;
      best = b;
    }
  }
  Eigen::Vector3d c(lo + (best + 0.5) * kBin, 0, 0);
  double scale = 0.002;
  for (int it = 0; it < 12; ++it) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    std::vector<double> res;
    res.reserve(s.size());
    const double k = 4.685 * scale;
    int n = 0;
    for (const auto& q : s) {
      const Eigen::Vector3d row(1, q.x(), q.y());
      const double r = q.z() - row.dot(c);
      if (std::abs(r) >= k) continue;
      const double w = (1 - (r / k) * (r / k)) * (1 - (r / k) * (r / k));
      A += w * row * row.transpose();
      b += w * row * q.z();
      res.push_back(std::abs(r));
      ++n;
    }
    if (n < min_points) return false;
    const Eigen::Vector3d next = A.ldlt().solve(b);
    if (!next.allFinite()) return false;
    c = next;
    std::nth_element(res.begin(), res.begin() + static_cast<std::ptrdiff_t>(res.size() / 2), res.end());
    scale = std::max(0.0002, 1.4826 * res[res.size() / 2]);
  }
  double ss = 0;
  int n = 0;
  for (const auto& q : s) {
    const double r = q.z() - Eigen::Vector3d(1, q.x(), q.y()).dot(c);
    if (std::abs(r) < 3 * scale) {
      ss += r * r;
      ++n;
    }
  }
  if (n < min_points) return false;
  out.c = c;
  out.inliers = n;
  out.rms = std::sqrt(ss / n);
  return true;
}

double quantile(std::vector<double> v, double q) {
  const auto k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

/// The middle line of a rim seen from above: along x, in slices, half way between its inner and
/// outer edge (each a profile of the sweep at the latest and earliest on the rim: their biases
/// cancel in the middle). y = e + f x; false with too few slices.
bool rimLine(const std::vector<Eigen::Vector2d>& xy, double half_length, double thickness, int min_points, double& e, double& f,
             int& used) {
  constexpr int kSlices = 16;
  std::vector<std::vector<double>> ys(kSlices);
  for (const auto& p : xy) {
    const int k = static_cast<int>((p.x() + half_length) / (2 * half_length) * kSlices);
    if (k >= 0 && k < kSlices) ys[static_cast<std::size_t>(k)].push_back(p.y());
  }
  Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  int slices = 0;
  used = 0;
  for (int k = 0; k < kSlices; ++k) {
    const auto& v = ys[static_cast<std::size_t>(k)];
    if (v.size() < 20) continue;
    const double inner = quantile(v, 0.01), outer = quantile(v, 0.99);
    if (std::abs(std::abs(outer - inner) - thickness) > 0.004) continue;  // not the whole rim seen here
    const double x = -half_length + (k + 0.5) * 2 * half_length / kSlices;
    const double mid = 0.5 * (inner + outer);
    A += Eigen::Vector2d(1, x) * Eigen::RowVector2d(1, x);
    b += Eigen::Vector2d(1, x) * mid;
    ++slices;
    used += static_cast<int>(v.size());
  }
  if (slices < 4 || used < min_points) return false;
  const Eigen::Vector2d c = A.ldlt().solve(b);
  e = c[0];
  f = c[1];
  return c.allFinite();
}

}  // namespace

BinLocation locateBin(const OrganizedCloud& cloud, const BinGeometry& nominal, const BinLocateOptions& o) {
  BinLocation out;
  Pose T = nominal.T_B_bin.pose();
  double lx = nominal.inner_size_m[0], ly = nominal.inner_size_m[1];
  const double h = nominal.wall_height_m, th = nominal.wall_thickness_m;
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(cloud.xyz.size() / 4);
  for (std::size_t i = 0; i < cloud.xyz.size(); ++i)
    if (cloud.valid(i)) pts.push_back(cloud.xyz[i].cast<double>());
  // The floor is most of a scan (about a million points): only some are gathered (robustLinear
  // uses 20,000 of a surface's points at most).
  const std::size_t floor_step = std::max<std::size_t>(1, pts.size() / 40000);
  for (int it = 0; it < std::max(1, o.iterations); ++it) {
    const double band = it == 0 ? o.search_m : std::min(o.search_m, 0.008);
    const Pose T_bin_B = T.inverse();
    std::vector<Eigen::Vector3d> floor, wall_p, wall_n;
    std::vector<Eigen::Vector2d> rim_p, rim_n;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d p = T_bin_B * pts[i];
      const bool inside_x = std::abs(p.x()) < lx / 2 - 0.02, inside_y = std::abs(p.y()) < ly / 2 - 0.02;
      if (i % floor_step == 0 && std::abs(p.z()) < band && inside_x && inside_y) floor.emplace_back(p.x(), p.y(), p.z());
      if (p.z() > 0.02 && p.z() < h - 0.01 && std::abs(p.y()) < ly / 2 - 0.01) {
        if (std::abs(p.x() - lx / 2) < band) wall_p.emplace_back(p.y(), p.z(), p.x());
        if (std::abs(p.x() + lx / 2) < band) wall_n.emplace_back(p.y(), p.z(), p.x());
      }
      if (std::abs(p.z() - h) < std::min(band, 0.006) && inside_x) {
        if (p.y() > ly / 2 - band && p.y() < ly / 2 + th + band) rim_p.emplace_back(p.x(), p.y());
        if (p.y() < -ly / 2 + band && p.y() > -ly / 2 - th - band) rim_n.emplace_back(p.x(), p.y());
      }
    }
    LinearFit f_floor, f_wp, f_wn;
    if (!robustLinear(floor, o.min_points, f_floor)) {
      out.reason = "too few points on the bin's floor (" + std::to_string(floor.size()) + ")";
      return out;
    }
    if (!robustLinear(wall_p, o.min_points, f_wp) || !robustLinear(wall_n, o.min_points, f_wn)) {
      out.reason = "too few points on the inner faces of the walls across the laser line (" + std::to_string(wall_p.size()) + ", " +
                   std::to_string(wall_n.size()) + ")";
      return out;
    }
    double e1 = 0, g1 = 0, e2 = 0, g2 = 0;
    int used1 = 0, used2 = 0;
    if (!rimLine(rim_p, lx / 2 - 0.02, th, o.min_points, e1, g1, used1) || !rimLine(rim_n, lx / 2 - 0.02, th, o.min_points, e2, g2, used2)) {
      out.reason = "the rims of the walls along the sweep are not seen whole (" + std::to_string(rim_p.size()) + ", " +
                   std::to_string(rim_n.size()) + " points): does the sweep reach beyond them (scan.margin_m)?";
      return out;
    }
    // The true bin in the current frame, to first order in its angles (A = psi, B = theta,
    // C = phi): floor z = t_z - theta x + phi y, walls x = t_x +- lx/2 - psi y + theta z, rims
    // y = t_y +- (ly/2 + th/2) + psi x - phi h. The next round refits in the frame found.
    const double theta = -std::atan(f_floor.c[1]);
    const double phi = std::atan(f_floor.c[2]);
    const double psi = -0.5 * (f_wp.c[1] + f_wn.c[1]);
    const double t_x = 0.5 * (f_wp.c[0] + f_wn.c[0]);
    const double t_y = 0.5 * (e1 + e2) + phi * h;
    const double t_z = f_floor.c[0] + f_floor.c[1] * t_x + f_floor.c[2] * t_y;
    lx = f_wp.c[0] - f_wn.c[0];
    ly = e1 - e2 - th;
    Pose delta = Pose::Identity();
    delta.linear() = rotationFromAbc(psi, theta, phi);
    delta.translation() = Eigen::Vector3d(t_x, t_y, t_z);
    T = T * delta;
    out.floor_points = f_floor.inliers;
    out.wall_points = f_wp.inliers + f_wn.inliers;
    out.rim_points = used1 + used2;
    out.floor_rms_m = f_floor.rms;
    out.wall_rms_m = std::max(f_wp.rms, f_wn.rms);
  }
  out.T_B_bin = T;
  out.inner_size_m = {lx, ly};
  const Pose N = nominal.T_B_bin.pose();
  out.moved_deg = rad2deg(Eigen::AngleAxisd(N.linear().transpose() * T.linear()).angle());
  for (double sx : {-0.5, 0.5})
    for (double sy : {-0.5, 0.5}) {
      const Eigen::Vector3d c(sx * nominal.inner_size_m[0], sy * nominal.inner_size_m[1], 0);
      out.moved_m = std::max(out.moved_m, (T * c - N * c).norm());
    }
  out.ok = T.matrix().allFinite() && lx > 0 && ly > 0;
  if (!out.ok) out.reason = "the fit did not give a bin";
  return out;
}

}  // namespace cell::perception

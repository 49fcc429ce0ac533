#include "controller/scan_plan.h"

#include <algorithm>
#include <vector>

namespace cell {

Pose ScanSweep::at(double t_s) const {
  const double s = duration_s > 0 ? std::clamp(t_s / duration_s, 0.0, 1.0) : 1.0;
  return interpolate(start, end, s);
}

ScanSweep planSweep(const BinGeometry& bin, const ScanConfig& scan, bool complementary) {
  const Pose T_B_bin = bin.T_B_bin.pose();
  const double half = bin.inner_size_m[1] / 2 + scan.margin_m;
  const auto& o = complementary ? scan.complementary_abc_deg : scan.abc_deg;
  const Eigen::Vector3d abc(o[0], o[1], o[2]);
  ScanSweep s;
  s.start = T_B_bin * poseFromXyzAbc({0, -half, scan.flange_height_m}, abc);
  s.end = T_B_bin * poseFromXyzAbc({0, +half, scan.flange_height_m}, abc);
  s.duration_s = 2 * half / scan.speed_mps;
  return s;
}

ScanSweep partialSweep(const ScanSweep& full, const BinGeometry& bin, double y0, double y1) {
  const Pose T_bin_B = bin.T_B_bin.pose().inverse();
  const double ys = (T_bin_B * full.start).translation().y(), ye = (T_bin_B * full.end).translation().y();
  auto fraction = [&](double y) { return std::clamp((y - ys) / (ye - ys), 0.0, 1.0); };
  double s0 = fraction(y0), s1 = fraction(y1);
  if (s0 > s1) std::swap(s0, s1);
  ScanSweep p;
  p.start = interpolate(full.start, full.end, s0);
  p.end = interpolate(full.start, full.end, s1);
  p.duration_s = full.duration_s * (s1 - s0);
  return p;
}

ScanSweep nearerWay(const ScanSweep& sweep, const Eigen::Vector3d& from, const Eigen::Vector3d& next) {
  const Eigen::Vector3d a = sweep.start.translation(), b = sweep.end.translation();
  ScanSweep out = sweep;
  // Written so that a distance that is not a number keeps the sweep as planned.
  if ((from - b).norm() + (a - next).norm() < (from - a).norm() + (b - next).norm()) std::swap(out.start, out.end);
  return out;
}

std::array<double, 2> unseenRows(const perception::OrganizedCloud& cloud, const BinGeometry& bin, double row_m, double min_seen) {
  // Each row (bin y) and column (bin x, the same width) of the inner footprint is seen where
  // some point lies in it, at any height; a row is seen where min_seen of its cells are.
  const double lx = bin.inner_size_m[0], ly = bin.inner_size_m[1];
  const int nx = std::max(1, static_cast<int>(lx / row_m)), ny = std::max(1, static_cast<int>(ly / row_m));
  std::vector<uint8_t> seen(static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny), 0);
  const Pose T_bin_B = bin.T_B_bin.pose().inverse();
  for (const Eigen::Vector3f& p : cloud.xyz) {
    if (!p.allFinite()) continue;
    const Eigen::Vector3d q = T_bin_B * p.cast<double>();
    const double u = (q.x() + 0.5 * lx) / row_m, v = (q.y() + 0.5 * ly) / row_m;
    if (!(u >= 0 && u < nx && v >= 0 && v < ny)) continue;
    seen[static_cast<std::size_t>(v) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(u)] = 1;
  }
  std::array<double, 2> span{1e9, -1e9};
  for (int r = 0; r < ny; ++r) {
    int n = 0;
    for (int c = 0; c < nx; ++c) n += seen[static_cast<std::size_t>(r) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(c)];
    if (n >= min_seen * nx) continue;
    span[0] = std::min(span[0], -0.5 * ly + r * row_m);
    span[1] = std::max(span[1], -0.5 * ly + (r + 1) * row_m);
  }
  return span;
}

}  // namespace cell

#include "controller/scan_plan.h"

#include <algorithm>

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

}  // namespace cell

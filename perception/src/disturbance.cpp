#include "perception/disturbance.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace cell::perception {

Mask changedPixels(const ImageView& before, const ImageView& after, const DisturbanceConfig& cfg) {
  Mask m;
  if (before.empty() || after.empty() || before.width != after.width || before.height != after.height) return m;
  const cv::Mat a(before.height, before.width, CV_8UC1, const_cast<uint8_t*>(before.data));
  const cv::Mat b(after.height, after.width, CV_8UC1, const_cast<uint8_t*>(after.data));
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  cv::Mat bin;
  cv::threshold(diff, bin, cfg.threshold, 255, cv::THRESH_BINARY);
  if (cfg.open_px > 0) {
    // Rectangular kernels are separable: an order of magnitude faster on 5 MP images.
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * cfg.open_px + 1, 2 * cfg.open_px + 1));
    cv::morphologyEx(bin, bin, cv::MORPH_OPEN, k);
  }
  if (cfg.dilate_px > 0) {
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * cfg.dilate_px + 1, 2 * cfg.dilate_px + 1));
    cv::dilate(bin, bin, k);
  }
  m.width = before.width;
  m.height = before.height;
  m.data.assign(bin.data, bin.data + static_cast<std::size_t>(m.width) * m.height);
  return m;
}

DisturbanceResult applyDisturbance(const Cloud& cloud, const std::vector<std::vector<int>>& patches,
                                   const Mask& mask, const CameraModel& camera, const Pose& T_B_C,
                                   const DisturbanceConfig& cfg) {
  DisturbanceResult r;
  r.changed_pixels = mask.count();
  if (mask.data.empty()) return r;
  const Pose T_C_B = T_B_C.inverse();
  std::vector<uint8_t> hit(cloud.size(), 0);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto uv = camera.project(T_C_B * cloud.xyz[i].cast<double>());
    if (!uv) continue;
    if (mask.at(static_cast<int>(std::lround(uv->x())), static_cast<int>(std::lround(uv->y())))) {
      hit[i] = 1;
      r.removed_points.push_back(static_cast<int>(i));
    }
  }
  r.touched_patches = touchedPatches(patches, hit, cfg);
  return r;
}

std::vector<int> touchedPatches(const std::vector<std::vector<int>>& patches, const std::vector<uint8_t>& hit,
                                const DisturbanceConfig& cfg) {
  // A patch is touched when enough of its points are flagged: the equivalent pixel count of
  // the points is compared with min_changed_px.
  std::vector<int> out;
  for (std::size_t p = 0; p < patches.size(); ++p) {
    int n = 0;
    for (int i : patches[p])
      if (i >= 0 && static_cast<std::size_t>(i) < hit.size()) n += hit[static_cast<std::size_t>(i)];
    if (n > 0 && (n >= cfg.min_changed_px / 4 || n * 5 >= static_cast<int>(patches[p].size())))
      out.push_back(static_cast<int>(p));
  }
  return out;
}

namespace {
/// The part [t0, t1] of the segment a -> b (camera frame) that can show in an image of w x h
/// pixels: in front of the camera and within the view's edges widened by `radius_m` and a
/// margin for the lens's distortion (Liang-Barsky against five planes). False when none can.
bool clipToView(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const CameraIntrinsics& k, double radius_m, double& t0,
                double& t1) {
  const double kx = 1.25 * std::max(k.cx, k.width - k.cx) / k.fx, ky = 1.25 * std::max(k.cy, k.height - k.cy) / k.fy;
  const Eigen::Vector3d d = b - a;
  t0 = 0;
  t1 = 1;
  // Each plane: n . p <= m.
  const double mx = radius_m * std::sqrt(1 + kx * kx), my = radius_m * std::sqrt(1 + ky * ky);
  const struct {
    Eigen::Vector3d n;
    double m;
  } planes[] = {{{1, 0, -kx}, mx}, {{-1, 0, -kx}, mx}, {{0, 1, -ky}, my}, {{0, -1, -ky}, my}, {{0, 0, -1}, -1e-3}};
  for (const auto& pl : planes) {
    const double num = pl.m - pl.n.dot(a), den = pl.n.dot(d);
    if (std::abs(den) < 1e-300) {
      if (num < 0) return false;
      continue;
    }
    const double t = num / den;
    if (den > 0) t1 = std::min(t1, t);
    else t0 = std::max(t0, t);
    if (t0 > t1) return false;
  }
  return true;
}
}  // namespace

void markCapsule(Mask& mask, const CameraModel& camera, const Pose& T_B_C, const Eigen::Vector3d& a_B,
                 const Eigen::Vector3d& b_B, double radius_m) {
  if (mask.data.empty() || !(radius_m >= 0) || !std::isfinite(radius_m)) return;
  const Pose T_C_B = T_B_C.inverse();
  cv::Mat m(mask.height, mask.width, CV_8UC1, mask.data.data());
  const Eigen::Vector3d a0 = T_C_B * a_B, b0 = T_C_B * b_B;
  if (!a0.allFinite() || !b0.allFinite()) return;
  // Only the part that can show is drawn: a segment running far out of the view (or behind the
  // camera) is cut to the view first.
  double t0 = 0, t1 = 1;
  if (!clipToView(a0, b0, camera.intrinsics(), radius_m, t0, t1)) return;
  const Eigen::Vector3d a = a0 + t0 * (b0 - a0), b = a0 + t1 * (b0 - a0);
  // Discs along it, each at its own depth, a third of the smaller radius apart; none wider than
  // the image, and at most a disc per pixel of the image's diagonal, four times over.
  const double f = camera.intrinsics().fx;
  const double diagonal = std::hypot(mask.width, mask.height);
  const double r_px = f * radius_m / std::max(a.z(), b.z());
  const auto pa = camera.project(a), pb = camera.project(b);
  if (!pa || !pb || !pa->allFinite() || !pb->allFinite()) return;
  const double len_px = std::min((*pb - *pa).norm(), 4 * diagonal);
  const int n = std::max(1, static_cast<int>(std::ceil(len_px / std::max(1.0, std::min(r_px, diagonal) / 3))));
  for (int i = 0; i <= n; ++i) {
    const Eigen::Vector3d c = a + (b - a) * (static_cast<double>(i) / n);
    const auto uv = camera.project(c);
    if (!uv || !(std::abs(uv->x()) < 1e6 && std::abs(uv->y()) < 1e6)) continue;
    const int r = static_cast<int>(std::clamp(std::ceil(f * radius_m / c.z()), 1.0, diagonal));
    cv::circle(m, cv::Point(static_cast<int>(std::lround(uv->x())), static_cast<int>(std::lround(uv->y()))), r, 255, cv::FILLED);
  }
}

}  // namespace cell::perception

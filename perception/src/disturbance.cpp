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

void markCapsule(Mask& mask, const CameraModel& camera, const Pose& T_B_C, const Eigen::Vector3d& a_B,
                 const Eigen::Vector3d& b_B, double radius_m) {
  if (mask.data.empty() || !(radius_m >= 0) || !std::isfinite(radius_m)) return;
  const Pose T_C_B = T_B_C.inverse();
  cv::Mat m(mask.height, mask.width, CV_8UC1, mask.data.data());
  // Discs along the segment, each at its own depth, a third of the smaller radius apart.
  const Eigen::Vector3d a = T_C_B * a_B, b = T_C_B * b_B;
  if (!a.allFinite() || !b.allFinite() || a.z() <= 0 || b.z() <= 0) return;
  const double f = camera.intrinsics().fx;
  const double diagonal = std::hypot(mask.width, mask.height);
  const double r_px = f * radius_m / std::max(a.z(), b.z());
  const auto pa = camera.project(a), pb = camera.project(b);
  if (!pa || !pb || !pa->allFinite() || !pb->allFinite()) return;
  // At most a disc per pixel of the image's diagonal (a segment running far out of the image
  // is not drawn finer than that), and no disc wider than the image.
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

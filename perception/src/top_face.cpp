#include "perception/top_face.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "common/geometry.h"

namespace cell::perception {

double topFacePatchSize(const PatchPca& pca) {
  // A face cut by the receiver's shadow or a neighbour is long and narrow: its length is
  // still the diameter. A whole face is round: its smaller extent is the robust one.
  const double lo = std::min(pca.length, pca.breadth), hi = std::max(pca.length, pca.breadth);
  return hi > 1.6 * lo ? hi : lo;
}

double radiusPrior(const PatchPca& pca, const TopFaceConfig& cfg) {
  return cfg.prior_slope * topFacePatchSize(pca) + cfg.prior_intercept;
}

namespace {

// A top inside a ring (a can's lid inside its rolled rim, a pellet's flat inside its chamfer)
// shows two concentric edges, and the stronger one may be the inner: the top's outline is the
// outermost edge beyond the circle found (out to `ratio` times its radius) that is concentric
// with it. Along each of 120 rays from the centre, the peaks of the radial gradient that are
// at least a third as strong as the circle's own edge and apart from it (a valley between);
// the outline is the outermost radius where half of the rays have such a peak (within a
// pixel). An edge beside the top (a neighbour's side) runs across a few rays only. Sampled on
// the unmasked image (the search mask's fade is an edge of its own).
double outerEdge(const cv::Mat& roi, cv::Point2d c, double r, double ratio) {
  constexpr int kRays = 120;
  if (!(ratio > 1) || !(r > 2)) return r;
  const int lo = static_cast<int>(std::ceil(r + 3)), hi = static_cast<int>(std::floor(r * ratio));
  if (hi < lo) return r;
  cv::Mat sm, gx, gy;
  cv::GaussianBlur(roi, sm, cv::Size(5, 5), 1.2);
  cv::Sobel(sm, gx, CV_32F, 1, 0, 3);
  cv::Sobel(sm, gy, CV_32F, 0, 1, 3);
  const int r0 = static_cast<int>(std::floor(r - 2));
  std::vector<double> prof(static_cast<std::size_t>(hi + 2 - r0));
  std::vector<double> own;
  std::vector<std::vector<double>> rays;
  for (int k = 0; k < kRays; ++k) {
    const double a = 2 * kPi * k / kRays, ca = std::cos(a), sa = std::sin(a);
    bool inside = true;
    for (int rho = r0; rho <= hi + 1; ++rho) {
      const int x = static_cast<int>(std::lround(c.x + rho * ca)), y = static_cast<int>(std::lround(c.y + rho * sa));
      if (x < 0 || y < 0 || x >= gx.cols || y >= gx.rows) {
        inside = false;
        break;
      }
      prof[static_cast<std::size_t>(rho - r0)] = std::abs(gx.at<float>(y, x) * ca + gy.at<float>(y, x) * sa);
    }
    if (!inside) continue;
    double e = 0;
    for (int rho = r0; rho <= r0 + 4; ++rho) e = std::max(e, prof[static_cast<std::size_t>(rho - r0)]);
    own.push_back(e);
    rays.push_back(prof);
  }
  if (rays.size() < kRays / 2) return r;
  std::vector<double> sorted = own;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
  const double s0 = sorted[sorted.size() / 2];
  if (!(s0 > 0)) return r;
  // Each ray's peaks beyond the circle, apart from its edge.
  std::vector<std::vector<int>> peaks;
  for (const auto& p : rays) {
    auto at = [&](int rho) { return p[static_cast<std::size_t>(rho - r0)]; };
    std::vector<int> mine;
    double valley = 1e30;
    for (int rho = static_cast<int>(std::ceil(r)); rho <= hi; ++rho) {
      const double g = at(rho);
      if (rho >= lo && g >= 0.35 * s0 && g >= at(rho - 1) && g >= at(rho + 1) && valley < 0.7 * std::min(g, s0)) mine.push_back(rho);
      valley = std::min(valley, g);
    }
    peaks.push_back(std::move(mine));
  }
  // The outermost radius with a peak on half of the rays.
  for (int rho = hi; rho >= lo; --rho) {
    int support = 0;
    double sum = 0;
    for (const auto& mine : peaks) {
      for (int q : mine)
        if (std::abs(q - rho) <= 1) {
          ++support;
          sum += q;
          break;
        }
    }
    if (support >= 0.5 * kRays) return sum / support;
  }
  return r;
}

}  // namespace

std::optional<TopFace> detectTopFace(const Cloud& patch, const PatchPca& pca, const ImageView& image,
                                     const CameraModel& camera, const Pose& T_B_C,
                                     const TopFaceConfig& cfg, double rim_radius_m) {
  if (image.empty() || patch.size() < 3) return std::nullopt;
  const Pose T_C_B = T_B_C.inverse();
  // Project the patch and find its image footprint.
  std::vector<cv::Point> px;
  px.reserve(patch.size());
  for (const auto& p : patch.xyz) {
    const auto uv = camera.project(T_C_B * p.cast<double>());
    if (uv && camera.inImage(*uv)) px.emplace_back(static_cast<int>(std::lround(uv->x())), static_cast<int>(std::lround(uv->y())));
  }
  if (px.size() < 3) return std::nullopt;
  const Eigen::Vector3d centre_C = T_C_B * pca.mean;
  const double depth = centre_C.z();
  if (depth <= 0) return std::nullopt;
  const double f = camera.intrinsics().fx;
  // The radius range: around the laser rim's circle when there is one; else from the patch
  // size, which a cut patch makes too small, so the range reaches further up than down.
  const double prior_px = (rim_radius_m > 0 ? rim_radius_m : radiusPrior(pca, cfg)) * f / depth;
  const double lo_f = rim_radius_m > 0 ? 1 - cfg.rim_tolerance : 1 - cfg.prior_tolerance;
  const double hi_f = rim_radius_m > 0 ? 1 + cfg.rim_tolerance : 1 + 2 * cfg.prior_tolerance;
  const int margin = static_cast<int>(2 * cfg.mask_margin_px + prior_px * hi_f);
  cv::Rect box = cv::boundingRect(px);
  box.x -= margin;
  box.y -= margin;
  box.width += 2 * margin;
  box.height += 2 * margin;
  box &= cv::Rect(0, 0, image.width, image.height);
  if (box.width < 8 || box.height < 8) return std::nullopt;
  const cv::Mat full(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.data));
  cv::Mat roi = full(box).clone();
  // Mask: the projected patch, closed and dilated so that the rim of the face is inside.
  cv::Mat mask = cv::Mat::zeros(roi.size(), CV_8UC1);
  std::vector<cv::Point> local;
  local.reserve(px.size());
  for (const auto& p : px) local.emplace_back(p.x - box.x, p.y - box.y);
  std::vector<cv::Point> hull;
  cv::convexHull(local, hull);
  cv::fillConvexPoly(mask, hull, 255);
  // The mask reaches past the largest circle searched (a rim at the range's top must be inside
  // it) and fades out smoothly over mask_margin_px: a hard mask edge is itself a circle-like
  // edge that the search would find.
  const int grow = std::max(1, static_cast<int>(cfg.mask_margin_px + prior_px * (hi_f - 1)));
  cv::dilate(mask, mask, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * grow + 1, 2 * grow + 1)));
  cv::Mat weight;
  mask.convertTo(weight, CV_32F, 1.0 / 255.0);
  const int feather = 2 * std::max(1, static_cast<int>(cfg.mask_margin_px)) + 1;
  cv::GaussianBlur(weight, weight, cv::Size(feather, feather), 0);
  // Local histogram equalisation; outside the mask the image fades to the mask's mean level.
  cv::Ptr<cv::CLAHE> clahe = cv::createCLAHE(cfg.clahe_clip, cv::Size(4, 4));
  cv::Mat eq;
  clahe->apply(roi, eq);
  const double mean_in = cv::mean(eq, mask)[0];
  cv::Mat eq_f;
  eq.convertTo(eq_f, CV_32F);
  cv::Mat blended = (eq_f - mean_in).mul(weight) + mean_in;
  cv::Mat work;
  blended.convertTo(work, CV_8U);
  cv::GaussianBlur(work, work, cv::Size(5, 5), 1.2);
  std::vector<cv::Vec3f> circles;
  // (at least 3 px either way: the range's ends are dropped below)
  const int rmin = std::max(2, static_cast<int>(std::floor(std::min(prior_px * lo_f, prior_px - 3))));
  const int rmax = std::max(rmin + 1, static_cast<int>(std::ceil(std::max(prior_px * hi_f, prior_px + 3))));
  cv::HoughCircles(work, circles, cv::HOUGH_GRADIENT, 1, std::max(4.0, prior_px), cfg.canny_high,
                   cfg.accumulator, rmin, rmax);
  // A circle at the end of the range is the range's limit, not an edge found in the image.
  circles.erase(std::remove_if(circles.begin(), circles.end(),
                               [&](const cv::Vec3f& c) { return c[2] <= rmin + 0.5 || c[2] >= rmax - 0.5; }),
                circles.end());
  if (circles.empty()) return std::nullopt;
  // The circle nearest to the projected patch centre wins.
  const auto uv_c = camera.project(centre_C);
  if (!uv_c) return std::nullopt;
  const cv::Point2d c_local(uv_c->x() - box.x, uv_c->y() - box.y);
  const cv::Vec3f* best = nullptr;
  double best_d = 1e18;
  for (const auto& c : circles) {
    const double d = std::hypot(static_cast<double>(c[0]) - c_local.x, static_cast<double>(c[1]) - c_local.y);
    if (d < best_d) {
      best_d = d;
      best = &c;
    }
  }
  if (best_d > prior_px * 1.5) return std::nullopt;
  TopFace tf;
  tf.centre_px = Eigen::Vector2d(static_cast<double>((*best)[0]) + box.x, static_cast<double>((*best)[1]) + box.y);
  tf.radius_px = outerEdge(roi, cv::Point2d((*best)[0], (*best)[1]), (*best)[2], cfg.outer_edge_ratio);
  // Back-project the centre ray onto the patch plane (B frame).
  const Eigen::Vector3d ray_B = T_B_C.linear() * camera.backProject(tf.centre_px);
  const Eigen::Vector3d o_B = T_B_C.translation();
  const double denom = pca.normal.dot(ray_B);
  if (std::abs(denom) < 1e-9) return std::nullopt;
  const double t = pca.normal.dot(pca.mean - o_B) / denom;
  tf.centroid = o_B + t * ray_B;
  // The circle must belong to this patch: its centre within the prior radius of the patch.
  if ((tf.centroid - pca.mean).norm() > std::max(0.005, radiusPrior(pca, cfg))) return std::nullopt;
  tf.normal = pca.normal;
  tf.radius_m = tf.radius_px * (T_C_B * tf.centroid).z() / f;
  return tf;
}

}  // namespace cell::perception

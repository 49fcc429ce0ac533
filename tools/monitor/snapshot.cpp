#include "snapshot.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <cstdio>
#include <stdexcept>

#include "perception/uncertainty.h"

namespace cell::monitor {
namespace {

cv::Scalar bgr(const unsigned char c[3]) { return {static_cast<double>(c[0]), static_cast<double>(c[1]), static_cast<double>(c[2])}; }

Eigen::Matrix4d pose(const std::array<double, 16>& m) {
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) T(r, k) = m[static_cast<std::size_t>(r * 4 + k)];
  return T;
}

std::vector<uint8_t> encode(const cv::Mat& img, bool jpeg) {
  std::vector<uint8_t> out;
  if (!cv::imencode(jpeg ? ".jpg" : ".png", img, out, jpeg ? std::vector<int>{cv::IMWRITE_JPEG_QUALITY, 88} : std::vector<int>{}))
    throw std::runtime_error(jpeg ? "cannot encode a JPEG" : "cannot encode a PNG");
  return out;
}

}  // namespace

bool projectToView(const View& v, const std::array<double, 3>& p_B, double& u, double& v_px) {
  const Eigen::Matrix4d T_C_B = pose(v.T_B_C).inverse();
  const Eigen::Vector4d p = T_C_B * Eigen::Vector4d(p_B[0], p_B[1], p_B[2], 1.0);
  if (p.z() <= 1e-6) return false;
  std::vector<cv::Point3d> obj{{p.x(), p.y(), p.z()}};
  std::vector<cv::Point2d> img;
  const cv::Mat K = (cv::Mat_<double>(3, 3) << v.fx, 0, v.cx, 0, v.fy, v.cy, 0, 0, 1);
  const cv::Mat D = (cv::Mat_<double>(1, 5) << v.dist[0], v.dist[1], v.dist[2], v.dist[3], v.dist[4]);
  cv::projectPoints(obj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, img);
  u = img[0].x;
  v_px = img[0].y;
  return true;
}

std::vector<std::array<double, 2>> ellipsoidOutline(const View& v, const std::array<double, 3>& c, const std::array<double, 9>& cov9,
                                                    double level, double scale) {
  Eigen::Matrix3d cov;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) cov(r, k) = cov9[static_cast<std::size_t>(r * 3 + k)];
  if (cov.trace() <= 0) return {};
  const auto e = perception::confidenceEllipsoid(Eigen::Vector3d(c[0], c[1], c[2]), cov, level);
  std::vector<cv::Point2f> pts;
  for (int i = 0; i <= 12; ++i)
    for (int j = 0; j < 24; ++j) {
      const double th = kPi * i / 12, ph = 2 * kPi * j / 24;
      const Eigen::Vector3d unit(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
      const Eigen::Vector3d p = e.centre + scale * (e.axes * unit.cwiseProduct(e.semi_axes_m));
      double u = 0, w = 0;
      if (projectToView(v, {p.x(), p.y(), p.z()}, u, w)) pts.emplace_back(static_cast<float>(u), static_cast<float>(w));
    }
  if (pts.size() < 3) return {};
  std::vector<cv::Point2f> hull;
  cv::convexHull(pts, hull);
  std::vector<std::array<double, 2>> out;
  for (const auto& h : hull) out.push_back({h.x, h.y});
  return out;
}

nlohmann::json renderSnapshot(const TelemetryModel& m, std::map<std::string, std::vector<uint8_t>>& png, int top_w, int top_h, double level,
                              double ellipse_scale, const BinGeometry* bin, const std::string& only, bool jpeg) {
  nlohmann::json out = nlohmann::json::object();
  const bool have_view = m.view.width > 0 && !m.view.data.empty() && (only.empty() || only == "camera");
  const bool have_cloud = !m.cloud.x.empty() && (only.empty() || only == "top");
  if (!have_view && !have_cloud) throw std::runtime_error("no camera view and no cloud in the telemetry yet");
  if (have_view) {
    const View& v = m.view;
    cv::Mat grey(v.height, v.width, CV_8UC1, const_cast<uint8_t*>(v.data.data()));
    cv::Mat img;
    cv::cvtColor(grey, img, cv::COLOR_GRAY2BGR);
    int drawn = 0, ellipses = 0;
    for (const auto& d : m.detections) {
      double u = 0, w = 0;
      if (!projectToView(v, d.centroid, u, w)) continue;
      // The approach normal, drawn from the surface outwards (towards the camera side).
      const double s = d.normal[2] < 0 ? -0.05 : 0.05;
      const std::array<double, 3> tip{d.centroid[0] + s * d.normal[0], d.centroid[1] + s * d.normal[1], d.centroid[2] + s * d.normal[2]};
      double tu = 0, tw = 0;
      if (projectToView(v, tip, tu, tw)) cv::line(img, {static_cast<int>(u), static_cast<int>(w)}, {static_cast<int>(tu), static_cast<int>(tw)}, bgr(MarkColors::kNormal), 1, cv::LINE_AA);
      const auto outline = ellipsoidOutline(v, d.centroid, d.centroid_cov, level, ellipse_scale);
      if (!outline.empty()) {
        std::vector<cv::Point> poly;
        for (const auto& q : outline) poly.emplace_back(static_cast<int>(std::lround(q[0])), static_cast<int>(std::lround(q[1])));
        cv::polylines(img, poly, true, bgr(MarkColors::kEllipse), 1, cv::LINE_8);
        ++ellipses;
      }
      if (d.graspable) {
        cv::circle(img, {static_cast<int>(std::lround(u)), static_cast<int>(std::lround(w))}, 9, bgr(MarkColors::kPending), 2);
      } else {
        const cv::Point c(static_cast<int>(std::lround(u)), static_cast<int>(std::lround(w)));
        cv::line(img, c + cv::Point(-6, 0), c + cv::Point(6, 0), bgr(MarkColors::kSkipped), 2);
        cv::line(img, c + cv::Point(0, -6), c + cv::Point(0, 6), bgr(MarkColors::kSkipped), 2);
      }
      ++drawn;
    }
    int picked = 0, failed = 0;
    for (const auto& p : m.picks) {
      double u = 0, w = 0;
      if (!projectToView(v, p.centroid, u, w)) continue;
      const cv::Point c(static_cast<int>(std::lround(u)), static_cast<int>(std::lround(w)));
      if (p.success) {
        cv::circle(img, c, 5, bgr(MarkColors::kPicked), cv::FILLED);
        ++picked;
      } else {
        cv::line(img, c + cv::Point(-6, -6), c + cv::Point(6, 6), bgr(MarkColors::kFailed), 2);
        cv::line(img, c + cv::Point(-6, 6), c + cv::Point(6, -6), bgr(MarkColors::kFailed), 2);
        ++failed;
      }
    }
    cv::putText(img, m.state + "  picked " + std::to_string(m.picked) + "/" + std::to_string(m.objects), {8, 20},
                cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1, cv::LINE_AA);
    if (ellipses > 0) {
      char legend[96];
      std::snprintf(legend, sizeof legend, "%.0f %% ellipsoids x%.0f", 100 * level, ellipse_scale);
      cv::putText(img, legend, {8, 40}, cv::FONT_HERSHEY_SIMPLEX, 0.45, bgr(MarkColors::kEllipse), 1, cv::LINE_AA);
    }
    png["camera"] = encode(img, jpeg);
    out["camera"] = {{"width", v.width}, {"height", v.height}, {"detections", drawn},
                     {"picked_marks", picked}, {"failed_marks", failed}, {"ellipses", ellipses}};
  }
  if (have_cloud) {
    const auto& c = m.cloud;
    // Turned like the camera view: image directions of B's x and y (the camera's rotation's
    // in-plane part, made a rotation or reflection); B y up when there is no view.
    Eigen::Matrix2d M;
    M << 1, 0, 0, -1;
    if (m.view.width > 0) {
      const Eigen::Matrix3d R_C_B = pose(m.view.T_B_C).inverse().topLeftCorner<3, 3>();
      const Eigen::JacobiSVD<Eigen::Matrix2d> svd(R_C_B.topLeftCorner<2, 2>(), Eigen::ComputeFullU | Eigen::ComputeFullV);
      if (svd.singularValues()(1) > 0.2) M = svd.matrixU() * svd.matrixV().transpose();
    }
    auto turn = [&](double x, double y) { return Eigen::Vector2d(M * Eigen::Vector2d(x, y)); };
    std::vector<Eigen::Vector2d> extent;
    for (std::size_t i = 0; i < c.x.size(); ++i) extent.push_back(turn(c.x[i], c.y[i]));
    std::vector<Eigen::Vector2d> inner, outer;
    if (bin) {
      const Eigen::Matrix4d T = bin->T_B_bin.pose().matrix();
      const double hx = bin->inner_size_m[0] / 2, hy = bin->inner_size_m[1] / 2, t = bin->wall_thickness_m;
      for (const auto& [sx, sy] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) {
        const Eigen::Vector4d a = T * Eigen::Vector4d(sx * hx, sy * hy, 0, 1), b = T * Eigen::Vector4d(sx * (hx + t), sy * (hy + t), 0, 1);
        inner.push_back(turn(a.x(), a.y()));
        outer.push_back(turn(b.x(), b.y()));
        extent.push_back(outer.back());
      }
    }
    Eigen::Vector2d lo = extent.front(), hi = extent.front();
    for (const auto& e : extent) {
      lo = lo.cwiseMin(e);
      hi = hi.cwiseMax(e);
    }
    const double margin = 40;
    const double scale = std::min((top_w - 2 * margin) / std::max(1e-3, hi.x() - lo.x()), (top_h - 2 * margin) / std::max(1e-3, hi.y() - lo.y()));
    auto at = [&](const Eigen::Vector2d& q) {
      return cv::Point(static_cast<int>(std::lround(margin + (q.x() - lo.x()) * scale)), static_cast<int>(std::lround(margin + (q.y() - lo.y()) * scale)));
    };
    auto px = [&](double x, double y) { return at(turn(x, y)); };
    cv::Mat top(top_h, top_w, CV_8UC3, cv::Scalar(30, 30, 30));
    auto poly = [&](const std::vector<Eigen::Vector2d>& q, const cv::Scalar& col) {
      std::vector<cv::Point> pts;
      for (const auto& e : q) pts.push_back(at(e));
      cv::polylines(top, pts, true, col, 1, cv::LINE_8);
    };
    if (bin) {
      poly(outer, {200, 200, 200});
      poly(inner, {120, 120, 120});
    }
    static const cv::Scalar kPalette[] = {{230, 120, 40}, {60, 180, 75}, {75, 25, 230}, {255, 225, 25}, {200, 130, 0},
                                          {180, 30, 145}, {240, 240, 70}, {50, 200, 255}, {190, 190, 250}, {128, 128, 0}};
    for (std::size_t i = 0; i < c.x.size(); ++i) {
      const cv::Scalar col = c.label[i] < 0 ? cv::Scalar(90, 90, 90) : kPalette[static_cast<std::size_t>(c.label[i]) % 10];
      cv::circle(top, px(c.x[i], c.y[i]), 1, col, cv::FILLED);
    }
    for (std::size_t i = 0; i < m.detections.size(); ++i) {
      const auto& d = m.detections[i];
      const cv::Point p = px(d.centroid[0], d.centroid[1]);
      cv::circle(top, p, 6, {255, 255, 255}, 1, cv::LINE_AA);
      cv::putText(top, std::to_string(i), p + cv::Point(8, -6), cv::FONT_HERSHEY_SIMPLEX, 0.4, {255, 255, 255}, 1, cv::LINE_AA);
    }
    for (const auto& p : m.picks)
      if (p.success) cv::circle(top, px(p.centroid[0], p.centroid[1]), 4, bgr(MarkColors::kPicked), cv::FILLED);
    // Axes of B at the lower left, and a scale bar of a round length about a fifth of the width.
    const cv::Point o(24, top_h - 24);
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d dir = M * Eigen::Vector2d(k == 0, k == 1);
      const cv::Point tip = o + cv::Point(static_cast<int>(std::lround(18 * dir.x())), static_cast<int>(std::lround(18 * dir.y())));
      const cv::Scalar col = k == 0 ? cv::Scalar(60, 60, 230) : cv::Scalar(60, 200, 60);
      cv::arrowedLine(top, o, tip, col, 1, cv::LINE_AA, 0, 0.3);
      cv::putText(top, k == 0 ? "x" : "y", tip + cv::Point(static_cast<int>(6 * dir.x()) - 3, static_cast<int>(6 * dir.y()) + 4),
                  cv::FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv::LINE_AA);
    }
    double bar_m = 0.01;
    for (const double b : {0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0})
      if (b * scale <= top_w / 5.0) bar_m = b;
    const int bar_px = static_cast<int>(std::lround(bar_m * scale));
    const cv::Point b0(top_w - 24 - bar_px, top_h - 20);
    cv::line(top, b0, b0 + cv::Point(bar_px, 0), {230, 230, 230}, 2);
    char label[32];
    std::snprintf(label, sizeof label, "%.0f mm", bar_m * 1e3);
    cv::putText(top, label, b0 + cv::Point(0, -6), cv::FONT_HERSHEY_SIMPLEX, 0.4, {230, 230, 230}, 1, cv::LINE_AA);
    cv::putText(top, "top view of the last scan (turned as the camera sees it): colour = region, rings = detections, discs = picked",
                cv::Point(8, 16), cv::FONT_HERSHEY_SIMPLEX, 0.38, {220, 220, 220}, 1, cv::LINE_AA);
    png["top"] = encode(top, jpeg);
    out["top"] = {{"width", top_w}, {"height", top_h}, {"points", c.x.size()},
                  {"px_per_m", scale}, {"scale_bar_m", bar_m}, {"bin_outline", bin != nullptr},
                  {"image_of_x", {M(0, 0), M(1, 0)}}, {"image_of_y", {M(0, 1), M(1, 1)}}};
  }
  return out;
}

nlohmann::json writeSnapshot(const TelemetryModel& m, const std::string& dir, int top_w, int top_h, double level, double ellipse_scale,
                             const BinGeometry* bin) {
  std::map<std::string, std::vector<uint8_t>> png;
  nlohmann::json out = renderSnapshot(m, png, top_w, top_h, level, ellipse_scale, bin);
  std::filesystem::create_directories(dir);
  for (const auto& [name, bytes] : png) {
    const std::string path = dir + "/" + name + ".png";
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    if (!f.flush()) throw std::runtime_error("cannot write " + path);
    out[name]["path"] = path;
  }
  return out;
}

}  // namespace cell::monitor

// cell-perceive: run the perception pipeline on a cloud file (and optionally the view image)
// and print the detections as JSON.
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <fstream>
#include <optional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "controller/config_loader.h"
#include "io/cloud_io.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "perception/pipeline.h"

namespace {
nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

/// The detections drawn for a person: the bin's part of the view (cropped, at most 1400 px
/// wide), the bin's rim, each detection's outline (a cylinder's silhouette, a top face's circle)
/// and approach normal, numbered as in the JSON's "objects", coloured by kind and graspability,
/// and a legend.
cv::Mat picture(const cv::Mat& gray, const cell::CameraModel& camera, const cell::Pose& T_B_C,
                const std::vector<cell::perception::Detection>& dets, const cell::BinGeometry* bin) {
  cv::Mat vis;
  cv::cvtColor(gray, vis, cv::COLOR_GRAY2BGR);
  const cell::Pose T_C_B = T_B_C.inverse();
  const Eigen::Vector3d eye = T_B_C.translation();
  auto proj = [&](const Eigen::Vector3d& p_B) -> std::optional<cv::Point> {
    const auto uv = camera.project(T_C_B * p_B);
    if (!uv) return std::nullopt;
    return cv::Point(static_cast<int>(std::lround(uv->x())), static_cast<int>(std::lround(uv->y())));
  };
  cv::Rect crop(0, 0, vis.cols, vis.rows);
  std::vector<cv::Point> rim;
  if (bin) {
    const cell::Pose T = bin->T_B_bin.pose();
    const double hx = bin->inner_size_m[0] / 2, hy = bin->inner_size_m[1] / 2;
    std::vector<cv::Point> corners;
    for (const double z : {0.0, bin->wall_height_m})
      for (const auto& [sx, sy] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}})
        if (const auto p = proj(T * Eigen::Vector3d(sx * (hx + bin->wall_thickness_m), sy * (hy + bin->wall_thickness_m), z))) {
          corners.push_back(*p);
          if (z > 0) rim.push_back(*p);
        }
    if (corners.size() == 8) {
      cv::Rect r = cv::boundingRect(corners);
      const int m = std::max(r.width, r.height) / 20;
      r = cv::Rect(r.x - m, r.y - m, r.width + 2 * m, r.height + 2 * m) & crop;
      if (r.area() > 0) crop = r;
    }
  }
  const double s = std::max(1.0, crop.width / 700.0);  // line widths and text in proportion to the crop
  const int thick = static_cast<int>(std::lround(2 * s));
  if (rim.size() == 4) cv::polylines(vis, rim, true, cv::Scalar(230, 230, 230), thick);
  const cv::Scalar kCylinder(60, 200, 60), kTop(230, 190, 40), kRefused(60, 60, 230);
  for (std::size_t i = 0; i < dets.size(); ++i) {
    const auto& d = dets[i];
    const bool top = d.kind == cell::perception::DetectionKind::TopFace;
    const cv::Scalar col = !d.graspable ? kRefused : top ? kTop : kCylinder;
    std::vector<cv::Point> outline;
    const Eigen::Vector3d a = d.axis.normalized();
    if (top) {
      const Eigen::Vector3d u = a.unitOrthogonal(), v = a.cross(u);
      for (int k = 0; k < 48; ++k) {
        const double t = 2 * M_PI * k / 48;
        if (const auto p = proj(d.centroid + d.radius_m * (std::cos(t) * u + std::sin(t) * v))) outline.push_back(*p);
      }
    } else {
      // The silhouette: the two lines at the radius, across the line of sight.
      Eigen::Vector3d n = a.cross(d.centroid - eye);
      n = n.norm() > 1e-9 ? n.normalized() : a.unitOrthogonal();
      const double half = std::max(d.length_m, 2 * d.radius_m) / 2;
      for (const Eigen::Vector3d& q : {Eigen::Vector3d(d.centroid - half * a + d.radius_m * n), Eigen::Vector3d(d.centroid + half * a + d.radius_m * n),
                                       Eigen::Vector3d(d.centroid + half * a - d.radius_m * n), Eigen::Vector3d(d.centroid - half * a - d.radius_m * n)})
        if (const auto p = proj(q)) outline.push_back(*p);
    }
    if (outline.size() >= 3) cv::polylines(vis, outline, true, col, thick, cv::LINE_AA);
    const auto c = proj(d.centroid);
    const auto tip = proj(d.centroid + 0.03 * d.approach_normal);
    if (!c) continue;
    if (tip) cv::arrowedLine(vis, *c, *tip, col, std::max(1, thick / 2), cv::LINE_AA, 0, 0.3);
    const std::string label = std::to_string(i);
    const cv::Point at = *c + cv::Point(static_cast<int>(8 * s), static_cast<int>(-8 * s));
    cv::putText(vis, label, at, cv::FONT_HERSHEY_SIMPLEX, 0.8 * s, cv::Scalar(0, 0, 0), thick + 3, cv::LINE_AA);
    cv::putText(vis, label, at, cv::FONT_HERSHEY_SIMPLEX, 0.8 * s, col, thick, cv::LINE_AA);
  }
  cv::Mat out = vis(crop).clone();
  if (out.cols > 1400) cv::resize(out, out, cv::Size(1400, static_cast<int>(std::lround(out.rows * 1400.0 / out.cols))), 0, 0, cv::INTER_AREA);
  // The legend, top left.
  const char* names[] = {"cylinder, graspable", "top face, graspable", "refused (reason in the JSON)"};
  const cv::Scalar cols[] = {kCylinder, kTop, kRefused};
  cv::rectangle(out, cv::Rect(4, 4, 300, 104), cv::Scalar(30, 30, 30), cv::FILLED);
  for (int k = 0; k < 3; ++k) {
    cv::rectangle(out, cv::Rect(12, 14 + 22 * k, 16, 14), cols[k], cv::FILLED);
    cv::putText(out, names[k], cv::Point(36, 26 + 22 * k), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(240, 240, 240), 1, cv::LINE_AA);
  }
  cv::putText(out, "N: index in the JSON's objects", cv::Point(12, 96), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(240, 240, 240), 1,
              cv::LINE_AA);
  return out;
}
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("cell-perceive", "Runs the perception on one cloud file (PCD or PLY; optional camera image) and writes the detections as JSON.");
  cmd.withConfig();
  std::string cloud_path, image_path, view_pose, method, png, ply, json_out;
  bool no_crop = false;
  cmd.path("--cloud", cloud_path, "the cloud, PCD (any encoding) or PLY, in metres", cell::cli::PathKind::Input, cell::cli::Need::Required);
  cmd.path("--image", image_path, "the camera image at the view pose (PNG)", cell::cli::PathKind::Input);
  cmd.option("--view-pose", view_pose, "flange pose T_B_E of the image, \"X Y Z A B C\" in KUKA mm/deg (default: camera.view_pose)");
  cmd.choice("--method", method, "cylinder estimator", {"msac", "ransac", "deterministic", "pcl"});
  cmd.flag("--no-crop", no_crop, "do not crop to the bin (a cloud from another cell or sensor)");
  cmd.path("--png", png, "draw the detections on the image (needs --image)", cell::cli::PathKind::Output);
  cmd.path("--ply", ply, "write the processed cloud coloured by region", cell::cli::PathKind::Output);
  cmd.path("--json", json_out, "write the detections here (- for stdout)", cell::cli::PathKind::Any, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  if (json_out != "-")
    if (const std::string why = cell::cli::pathProblem(json_out, cell::cli::PathKind::Output); !why.empty()) cmd.fail("--json: " + why);
  if (!png.empty() && image_path.empty()) cmd.fail("--png draws on the view image: give --image as well");
  auto common = cmd.common();
  if (!method.empty()) common.overrides.push_back("perception.estimator.method=" + method);
  const cell::CellConfig cfg = cell::loadConfigOrExit(common, "cell-perceive");

  cell::perception::OrganizedCloud cloud;
  try {
    cloud = cell::io::readCloud(cloud_path);
  } catch (const std::exception& e) {
    std::cerr << "cell-perceive: " << e.what() << "\n";
    return 2;
  }
  cell::Pose T_B_E = cfg.camera.view_pose.pose();
  if (!view_pose.empty()) {
    std::istringstream s(view_pose);
    cell::KukaPose k;
    if (!(s >> k.x_mm >> k.y_mm >> k.z_mm >> k.a_deg >> k.b_deg >> k.c_deg)) cmd.fail("--view-pose needs six numbers");
    T_B_E = cell::poseFromKuka(k);
  }
  cv::Mat image;
  if (!image_path.empty()) {
    image = cv::imread(image_path, cv::IMREAD_GRAYSCALE);
    if (image.empty()) {
      std::cerr << "cell-perceive: " << image_path << ": cannot read the image\n";
      return 2;
    }
  }
  const cell::CameraModel camera(cfg.camera.intrinsics.k);
  cell::perception::PerceptionInput in;
  in.cloud = &cloud;
  in.bin = no_crop ? nullptr : &cfg.bin;
  // Bin scans are taken from above; other clouds are in their sensor's frame (origin).
  in.viewpoint = no_crop ? Eigen::Vector3f(Eigen::Vector3f::Zero())
                         : Eigen::Vector3f((cfg.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1.0)).cast<float>());
  if (!image.empty()) {
    in.image = {image.cols, image.rows, image.data};
    in.camera = &camera;
    in.T_B_C = T_B_E * cfg.frames.T_E_C.pose();
  }
  const auto out = cell::perception::perceive(in, cfg.perception);

  nlohmann::json j;
  j["objects"] = nlohmann::json::array();
  for (const auto& d : out.detections) {
    const cell::KukaPose k = cell::kukaFromPose(d.T_B_T);
    j["objects"].push_back({{"kind", toString(d.kind)},
                            {"centroid_m", vec(d.centroid)},
                            {"axis", vec(d.axis)},
                            {"approach_normal", vec(d.approach_normal)},
                            {"radius_m", d.radius_m},
                            {"length_m", d.length_m},
                            {"length_seen_m", d.length_seen_m},
                            {"pieces", d.pieces},
                            {"circle_from", cell::perception::circleFrom(d)},
                            {"recessed", d.recessed},
                            {"inliers", d.inliers},
                            {"graspable", d.graspable},
                            {"refusal", d.refusal ? d.refusal : ""},
                            {"quality", {{"inlier_ratio", d.quality.inlier_ratio}, {"arc_deg", d.quality.arc_deg},
                                         {"rms_m", d.quality.rms_m}, {"plane_rms_m", d.quality.plane_rms_m}}},
                            {"kuka_xyzabc", {k.x_mm, k.y_mm, k.z_mm, k.a_deg, k.b_deg, k.c_deg}}});
  }
  const auto& sc = out.scale;
  j["scale"] = {{"mode", sc.automatic ? "auto" : "fixed"},
                {"spacing_m", sc.spacing_m},
                {"noise_m", sc.noise_m},
                {"voxel_m", sc.voxel_m},
                {"normal_radius_m", sc.normal_radius_m},
                {"region_radius_m", sc.region_radius_m},
                {"inlier_m", sc.inlier_m},
                {"region_min_size", sc.region_min_size}};
  j["timings_ms"] = nlohmann::json::object();
  for (const auto& [stage, ms] : out.timings_ms) j["timings_ms"][stage] = ms;
  j["timings_ms"]["total"] = out.totalMs();
  j["points"] = {{"input", cloud.validCount()}, {"processed", out.cloud.size()}, {"patches", out.patches.size()}};
  if (json_out == "-") {
    std::cout << j.dump(1) << std::endl;
  } else {
    std::ofstream f(json_out);
    f << j.dump(1) << "\n";
    if (!f.flush()) {
      std::cerr << "cell-perceive: " << json_out << ": write failed\n";
      return 1;
    }
  }

  if (!ply.empty()) {
    std::vector<std::array<uint8_t, 3>> rgb(out.cloud.size(), {90, 90, 90});
    for (std::size_t p = 0; p < out.patches.size(); ++p) {
      const std::array<uint8_t, 3> c{static_cast<uint8_t>(60 + (p * 97) % 190), static_cast<uint8_t>(60 + (p * 57) % 190),
                                     static_cast<uint8_t>(60 + (p * 151) % 190)};
      for (int i : out.patches[p]) rgb[static_cast<std::size_t>(i)] = c;
    }
    try {
      cell::io::writePly(ply, out.cloud.xyz, &rgb);
    } catch (const std::exception& e) {
      std::cerr << "cell-perceive: " << e.what() << "\n";
      return 1;
    }
  }
  if (!png.empty() && !image.empty()) {
    const cv::Mat vis = picture(image, camera, in.T_B_C, out.detections, no_crop ? nullptr : &cfg.bin);
    if (!cv::imwrite(png, vis)) {
      std::cerr << "cell-perceive: " << png << ": write failed\n";
      return 1;
    }
  }
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-perceive", [&] { return toolMain(argc, argv); });
}

// fit-uncertainty: learns from the cell's own journal of picks and writes a config snippet.
//  - Radius prior of top faces: radius = slope * patch size + intercept, least squares over
//    the picks whose radius the camera measured (radius_from_image).
//  - Noise model: each successful pick says which correction held (0 for a first-attempt
//    success); those corrections sample the estimates' errors. Their mean squared Mahalanobis
//    distance under the predicted covariances, per degree of freedom, is the factor by which
//    the predicted variances were too small (or large); the calibration sigmas of
//    perception.uncertainty are scaled by its square root (clamped to [0.5, 4] per refit).
//    First-attempt successes only bound the error by the grasp tolerance, so the factor is a
//    conservative lower estimate when few picks needed a retry.
#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "controller/config_loader.h"
#include "common/cli.h"
#include "io/output_path.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("fit-uncertainty", "Fits the pose uncertainty model from a pick journal into a config fragment.");
  cmd.withConfig();
  std::string journal, out, json_out;
  cmd.path("--journal", journal, "the pick journal (JSON lines)", cell::cli::PathKind::Input, cell::cli::Need::Required);
  cmd.path("--out", out, "the YAML fragment to write", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.path("--json", json_out, "write the fit here", cell::cli::PathKind::Output);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  const CellConfig cfg = loadConfigOrExit(common, "fit-uncertainty");
  std::ifstream in(journal);
  if (!in) {
    std::fprintf(stderr, "fit-uncertainty: cannot read %s\n", journal.c_str());
    return 2;
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n_radius = 0, n_picks = 0, n_retry = 0, bad_lines = 0;
  double m2_sum = 0;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty()) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const std::exception&) {
      ++bad_lines;  // a torn last line after a crash: skipped, counted
      continue;
    }
    if (!j.value("success", false)) continue;
    if (j.value("kind", "") == "top_face" && j.value("radius_from_image", false) && j.contains("patch_size_m")) {
      const double x = j["patch_size_m"], y = j["radius_m"];
      sx += x;
      sy += y;
      sxx += x * x;
      sxy += x * y;
      ++n_radius;
    }
    if (!j.contains("uncertainty") || !j["uncertainty"].is_object() || !j.contains("success_offset_m")) continue;
    const auto& c = j["uncertainty"]["centroid_cov_m2"];
    Eigen::Matrix3d cov;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) cov(r, k) = c[static_cast<std::size_t>(r * 3 + k)];
    const Eigen::Vector3d o(j["success_offset_m"][0], j["success_offset_m"][1], j["success_offset_m"][2]);
    const Eigen::LLT<Eigen::Matrix3d> llt(cov);
    if (llt.info() != Eigen::Success) continue;  // not positive definite: no information
    const double m2 = o.dot(llt.solve(o));
    m2_sum += m2;
    ++n_picks;
    if (o.norm() > 0) ++n_retry;
  }
  nlohmann::json result = {{"journal", journal}, {"lines", line_no}, {"unreadable_lines", bad_lines}};
  const auto& tf = cfg.perception.top_face;
  double slope = tf.prior_slope, intercept = tf.prior_intercept;
  const double den = n_radius * sxx - sx * sx;
  if (n_radius >= 3 && std::abs(den) > 1e-12) {
    slope = (n_radius * sxy - sx * sy) / den;
    intercept = (sy - slope * sx) / n_radius;
    result["radius_prior"] = {{"samples", n_radius}, {"slope", slope}, {"intercept_m", intercept}};
  } else {
    result["radius_prior"] = {{"samples", n_radius}, {"kept", "fewer than 3 camera-measured top faces"}};
  }
  const auto& uc = cfg.perception.uncertainty;
  double scale = 1.0;
  if (n_picks >= 10) {
    const double factor = m2_sum / (3.0 * n_picks);
    scale = std::clamp(std::sqrt(std::max(factor, 1e-12)), 0.5, 4.0);
    result["noise_model"] = {{"picks", n_picks}, {"with_retry", n_retry}, {"variance_factor", factor}, {"sigma_scale", scale}};
  } else {
    result["noise_model"] = {{"picks", n_picks}, {"kept", "fewer than 10 picks with a covariance"}};
  }
  std::ofstream o(out);
  o << "# written by fit-uncertainty from " << journal << " (" << n_picks << " picks, " << n_retry << " with a retry, "
    << n_radius << " camera-measured top faces)\n"
    << "# use: cell-controller --config CELL.yaml --overlay " << out << " (or paste into the config)\n"
    << "perception:\n"
    << "  top_face:\n"
    << "    prior_slope: " << slope << "\n"
    << "    prior_intercept: " << intercept << "\n"
    << "  uncertainty:\n"
    << "    scanner_translation_sigma_m: " << uc.scanner_translation_sigma_m * scale << "\n"
    << "    scanner_rotation_sigma_deg: " << uc.scanner_rotation_sigma_deg * scale << "\n"
    << "    camera_translation_sigma_m: " << uc.camera_translation_sigma_m * scale << "\n"
    << "    camera_rotation_sigma_deg: " << uc.camera_rotation_sigma_deg * scale << "\n";
  if (!o) {
    std::fprintf(stderr, "fit-uncertainty: cannot write %s\n", out.c_str());
    return 1;
  }
  if (!json_out.empty()) cell::io::writeText(json_out, result.dump(1) + "\n");
  std::cout << result.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("fit-uncertainty", [&] { return toolMain(argc, argv); });
}

// cell-sim-scene: generate a seeded simulated bin, sweep the scanner over it and write the
// organized scan (base frame), the camera view and the ground truth.
#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include "controller/config_loader.h"
#include "controller/scan_plan.h"
#include "drivers/sim/sim_cell.h"
#include "io/cloud_io.h"
#include "io/tool_args.h"
#include "perception/scan_assembler.h"

namespace {
double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

int main(int argc, char** argv) {
  const auto common = cell::parseCommonArgs(argc, argv);
  cell::io::ToolArgs args("cell-sim-scene", common.rest,
                          "usage: cell-sim-scene [--config FILE] [--set k=v]... [--seed N] "
                          "[--objects K] --out DIR [--no-image]");
  const cell::CellConfig cfg = cell::loadConfigOrExit(common, "cell-sim-scene");
  const auto seed = static_cast<uint64_t>(args.integer("--seed", static_cast<long long>(cfg.sim.seed)));
  const int objects = static_cast<int>(args.integer("--objects", cfg.sim.objects));
  const std::string out_dir = args.value("--out");
  const bool no_image = args.flag("--no-image");
  args.finish();
  if (out_dir.empty()) args.die("--out DIR is required");
  std::filesystem::create_directories(out_dir);

  cell::SimConfig sim = cfg.sim;
  sim.objects = objects;
  cell::sim::SimCell simcell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, sim);
  auto t0 = std::chrono::steady_clock::now();
  const int placed = simcell.generate(seed);
  const double scene_ms = msSince(t0);

  // Sweep: profile k at k / rate along the planned line; the pose samples are what the
  // robot would report, every 4 ms.
  const cell::ScanSweep sweep = cell::planSweep(cfg.bin, cfg.scan);
  const int n_profiles = static_cast<int>(sweep.duration_s * cfg.scanner.rate_hz);
  std::vector<cell::Profile> profiles(static_cast<std::size_t>(n_profiles));
  std::vector<cell::StampedPose> poses;
  for (int64_t t = 0; t <= static_cast<int64_t>(sweep.duration_s * 1e9) + 4'000'000; t += 4'000'000) {
    poses.push_back({t, sweep.at(static_cast<double>(t) * 1e-9)});
  }
  cell::Rng rng(seed ^ 0x5eedULL);
  std::vector<int> hit_ids;
  std::set<int> visible;
  std::vector<int> hits_per_object(static_cast<std::size_t>(placed), 0);
  t0 = std::chrono::steady_clock::now();
  const cell::Pose T_E_L = cfg.frames.T_E_L.pose();
  for (int k = 0; k < n_profiles; ++k) {
    const int64_t stamp = static_cast<int64_t>(k * 1e9 / cfg.scanner.rate_hz);
    auto& p = profiles[static_cast<std::size_t>(k)];
    simcell.scanner().render(simcell.world(), sweep.at(static_cast<double>(stamp) * 1e-9) * T_E_L, rng, p, &hit_ids);
    p.stamp_ns = stamp;
    p.counter = static_cast<uint32_t>(k) & cell::kProfileCounterMask;
    for (int id : hit_ids)
      if (id >= 0) ++hits_per_object[static_cast<std::size_t>(id)];
  }
  const double sweep_ms = msSince(t0);
  for (int i = 0; i < placed; ++i)
    if (hits_per_object[static_cast<std::size_t>(i)] >= 50) visible.insert(i);

  t0 = std::chrono::steady_clock::now();
  std::vector<cell::perception::ProfileView> views;
  for (const auto& p : profiles) {
    views.push_back({p.stamp_ns, p.x_m.data(), p.z_m.data(), p.intensity.data(), static_cast<int>(p.size())});
  }
  cell::perception::OrganizedCloud cloud;
  cell::perception::ScanAssembler(T_E_L).assemble(views, poses, cloud);
  const double assemble_ms = msSince(t0);
  cell::io::writePcd(out_dir + "/scan.pcd", cloud);

  double image_ms = 0;
  if (!no_image) {
    t0 = std::chrono::steady_clock::now();
    cell::Image img;
    const cell::Pose T_B_C = cfg.camera.view_pose.pose() * cfg.frames.T_E_C.pose();
    simcell.camera().render(simcell.world(), T_B_C, rng, img);
    image_ms = msSince(t0);
    cv::imwrite(out_dir + "/image.png", cv::Mat(img.height, img.width, CV_8UC1, img.data.data()));
  }
  std::ofstream(out_dir + "/truth.json") << simcell.world().truthJson() << "\n";

  nlohmann::json summary = {
      {"seed", seed},
      {"objects", placed},
      {"objects_requested", objects},
      {"visible_objects", visible.size()},
      {"profiles", n_profiles},
      {"raw_points", static_cast<std::size_t>(n_profiles) * static_cast<std::size_t>(cfg.scanner.points_per_profile)},
      {"points", cloud.validCount()},
      {"timings_ms", {{"scene", scene_ms}, {"sweep", sweep_ms}, {"assemble", assemble_ms}, {"image", image_ms}}},
      {"out", out_dir}};
  std::cout << summary.dump(1) << std::endl;
  return 0;
}

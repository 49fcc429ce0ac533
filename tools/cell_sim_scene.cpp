// cell-sim-scene: generate a seeded simulated bin, sweep the scanner over it and write the
// organized scan (base frame), the camera view and the ground truth.
#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "controller/config_loader.h"
#include "drivers/sim/sim_cell.h"
#include "io/cloud_io.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "io/sim_scan.h"

namespace {
double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("cell-sim-scene", "Generates one simulated bin and writes its scan (PCD), camera image (PNG) and truth (JSON).");
  cmd.withConfig();
  std::uint64_t seed_arg = 0;
  int objects_arg = 0;
  std::string out_dir, encoding_name = "binary";
  bool no_image = false;
  cmd.option("--seed", seed_arg, "the bin's seed (default: sim.seed)", {0, 9.2e18, false});
  cmd.option("--objects", objects_arg, "objects in the bin (default: sim.objects)", {1, 200, false});
  cmd.path("--out", out_dir, "folder for scan.pcd, image.png and truth.json", cell::cli::PathKind::OutputDir, cell::cli::Need::Required);
  cmd.flag("--no-image", no_image, "no camera image");
  cmd.choice("--pcd-encoding", encoding_name, "PCD encoding", {"ascii", "binary", "binary_compressed"});
  cmd.parse(argc, argv);
  const cell::CellConfig cfg = cell::loadConfigOrExit(cmd.common(), "cell-sim-scene");
  const std::uint64_t seed = cmd.given("--seed") ? seed_arg : cfg.sim.seed;
  const int objects = cmd.given("--objects") ? objects_arg : cfg.sim.objects;
  const cell::io::PcdEncoding encoding = cell::io::pcdEncodingFromString(encoding_name);
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec || !std::filesystem::is_directory(out_dir)) {
    std::cerr << "cell-sim-scene: " << out_dir << ": cannot create the output folder"
              << (ec ? ": " + ec.message() : std::string(" (a file of that name exists)")) << "\n";
    return 2;
  }

  cell::SimConfig sim = cfg.sim;
  sim.objects = objects;
  cell::sim::SimCell simcell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, sim);
  auto t0 = std::chrono::steady_clock::now();
  const int placed = simcell.generate(seed);
  const double scene_ms = msSince(t0);

  cell::Rng rng(seed ^ 0x5eedULL);
  t0 = std::chrono::steady_clock::now();
  const cell::io::SimScanResult scan = cell::io::simulateScan(simcell, cfg, rng);
  const double sweep_ms = msSince(t0);
  const cell::perception::OrganizedCloud& cloud = scan.cloud;
  int visible = 0;
  for (int h : scan.hits_per_object) visible += h >= 50 ? 1 : 0;
  try {
    cell::io::writePcd(out_dir + "/scan.pcd", cloud, encoding);
  } catch (const std::exception& e) {
    std::cerr << "cell-sim-scene: " << e.what() << "\n";
    return 1;
  }

  double image_ms = 0;
  if (!no_image) {
    t0 = std::chrono::steady_clock::now();
    cell::Image img;
    cell::io::simulateImage(simcell, cfg, rng, img);
    image_ms = msSince(t0);
    if (!cv::imwrite(out_dir + "/image.png", cv::Mat(img.height, img.width, CV_8UC1, img.data.data())))
      throw std::runtime_error(out_dir + "/image.png: write failed");
  }
  cell::io::writeText(out_dir + "/truth.json", simcell.world().truthJson() + "\n");

  nlohmann::json summary = {
      {"seed", seed},
      {"objects", placed},
      {"objects_requested", objects},
      {"visible_objects", visible},
      {"profiles", scan.profiles},
      {"raw_points", static_cast<std::size_t>(scan.profiles) * static_cast<std::size_t>(cfg.scanner.points_per_profile)},
      {"points", cloud.validCount()},
      {"timings_ms", {{"scene", scene_ms}, {"sweep_and_assemble", sweep_ms}, {"image", image_ms}}},
      {"out", out_dir}};
  std::cout << summary.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-sim-scene", [&] { return toolMain(argc, argv); });
}

// bench-pipeline: the full perception pipeline on a simulated 20-object bin scan against a
// reference made of stock PCL stages on the same scan. Median wall time of repeated runs.
#include <chrono>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "bench/pcl_reference_pipeline.h"
#include "controller/config_loader.h"
#include "io/sim_scan.h"
#include "io/synthetic_patch.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "perception/pipeline.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("bench-pipeline", "Time of the perception pipeline on a simulated scan against a stock PCL pipeline, as JSON.");
  cmd.withConfig();
  std::uint64_t seed = 1;
  int runs = 9, ref_runs = 3;
  std::string json_out;
  cmd.option("--seed", seed, "seed of the scene", {0, 9.2e18});
  cmd.option("--runs", runs, "timed runs of ours", {1, 10000});
  cmd.option("--reference-runs", ref_runs, "timed runs of the PCL reference (0: none)", {0, 1000});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  CellConfig cfg = loadConfigOrExit(common, "bench-pipeline");
  cfg.sim.objects = 20;
  sim::SimCell cell(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim);
  cell.generate(seed);
  Rng rng(seed);
  const io::SimScanResult scan = io::simulateScan(cell, cfg, rng);

  perception::PerceptionInput in;
  in.cloud = &scan.cloud;
  in.bin = &cfg.bin;
  in.viewpoint = (cfg.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
  std::vector<double> ours;
  std::map<std::string, std::vector<double>> stages;
  std::size_t detections = 0;
  for (int r = 0; r < runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto out = perception::perceive(in, cfg.perception);
    ours.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    for (const auto& [s, ms] : out.timings_ms) stages[s].push_back(ms);
    detections = out.detections.size();
  }
  std::vector<double> ref;
  bench::ReferenceResult rr;
  for (int r = 0; r < ref_runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    rr = bench::runPclReference(scan.cloud, cfg.bin, cfg.perception);
    ref.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  nlohmann::json st = nlohmann::json::object();
  for (auto& [s, v] : stages) st[s] = io::median(v);
  nlohmann::json rst = nlohmann::json::object();
  for (const auto& [s, ms] : rr.stages_ms) rst[s] = ms;
  const double med = io::median(ours), rmed = io::median(ref);
  const nlohmann::json j = {{"raw_points", scan.cloud.xyz.size()},
                            {"valid_points", scan.cloud.validCount()},
                            {"median_ms", med},
                            {"reference_median_ms", rmed},
                            {"ratio", rmed / std::max(med, 1e-6)},
                            {"stages_ms", st},
                            {"reference_stages_ms", rst},
                            {"detections", detections},
                            {"reference_clusters", rr.clusters},
                            {"reference_cylinders", rr.cylinders},
                            {"runs", runs},
                            {"reference_runs", ref_runs},
                            {"seed", seed}};
  cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-pipeline", [&] { return toolMain(argc, argv); });
}

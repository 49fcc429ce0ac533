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
#include "io/tool_args.h"
#include "perception/pipeline.h"

using namespace cell;

int main(int argc, char** argv) {
  auto common = parseCommonArgs(argc, argv);
  io::ToolArgs args("bench-pipeline", common.rest,
                    "usage: bench-pipeline [--config FILE] [--set k=v]... [--seed S] [--runs N] [--reference-runs M] --json OUT");
  const auto seed = static_cast<uint64_t>(args.integer("--seed", 1));
  const int runs = static_cast<int>(args.integer("--runs", 9));
  const int ref_runs = static_cast<int>(args.integer("--reference-runs", 3));
  const std::string json_out = args.value("--json");
  args.finish();
  if (json_out.empty()) args.die("--json OUT is required");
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
  std::ofstream(json_out) << j.dump(1) << "\n";
  std::cout << j.dump(1) << std::endl;
  return 0;
}

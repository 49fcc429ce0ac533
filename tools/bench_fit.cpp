// bench-fit: our MSAC against the PCL reference (SACSegmentationFromNormals, SACMODEL_CYLINDER)
// on the same synthetic pellet patches: time and errors per case, median speedup.
#include <chrono>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "controller/config_loader.h"
#include "io/synthetic_patch.h"
#include "common/cli.h"
#include "io/output_path.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("bench-fit", "Cylinder fit accuracy and speed per estimator on synthetic patches, as JSON.");
  cmd.withConfig();
  std::uint64_t seed = 1;
  bool quick = false;
  int reps = 0;
  std::string json_out;
  cmd.option("--seed", seed, "seed of the patches", {0, 9.2e18});
  cmd.flag("--quick", quick, "one repetition (the smoke test)");
  cmd.option("--reps", reps, "repetitions (default 5, 1 with --quick)", {1, 1000, false});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  if (!cmd.given("--reps")) reps = quick ? 1 : 5;
  auto common = cmd.common();

  const CellConfig cfg = loadConfigOrExit(common, "bench-fit");
  perception::EstimatorConfig ours = cfg.perception.estimator;
  ours.method = "msac";
  perception::EstimatorConfig ref = ours;
  ref.method = "pcl";
  const auto est_ours = perception::makeEstimator(ours);
  const auto est_pcl = perception::makeEstimator(ref);

  nlohmann::json cases = nlohmann::json::array();
  std::vector<double> speedups;
  const std::vector<int> sizes = quick ? std::vector<int>{2000} : std::vector<int>{2000, 5000, 20000};
  for (int n : sizes) {
    for (double f : {0.0, 0.3, 0.6}) {
      std::vector<double> t_ours, t_pcl, a_ours, a_pcl, r_ours, r_pcl, c_ours, c_pcl;
      for (int r = 0; r < reps; ++r) {
        Rng rng(seed * 104729 + static_cast<uint64_t>(n + static_cast<int>(f * 100) * 7 + r));
        io::TruePellet truth;
        const perception::Cloud patch = io::pelletPatch(rng, n, f, 0.0001, truth);
        auto run = [&](const perception::CylinderEstimator& e, std::vector<double>& t, std::vector<double>& a,
                       std::vector<double>& rr, std::vector<double>& c) {
          const auto t0 = std::chrono::steady_clock::now();
          const auto fit = e.fit(patch);
          t.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
          const io::FitErrors err = io::fitErrors(fit, truth);
          a.push_back(err.axis_deg);
          rr.push_back(err.radius_mm);
          c.push_back(err.centroid_mm);
        };
        run(*est_ours, t_ours, a_ours, r_ours, c_ours);
        run(*est_pcl, t_pcl, a_pcl, r_pcl, c_pcl);
      }
      const double mo = io::median(t_ours), mp = io::median(t_pcl);
      speedups.push_back(mp / std::max(mo, 1e-6));
      cases.push_back({{"points", n},
                       {"outliers", f},
                       {"ours_ms", mo},
                       {"pcl_ms", mp},
                       {"ours_axis_deg", io::median(a_ours)},
                       {"pcl_axis_deg", io::median(a_pcl)},
                       {"ours_radius_mm", io::median(r_ours)},
                       {"pcl_radius_mm", io::median(r_pcl)},
                       {"ours_centroid_mm", io::median(c_ours)},
                       {"pcl_centroid_mm", io::median(c_pcl)}});
    }
  }
  const nlohmann::json j = {{"cases", cases}, {"speedup_median", io::median(speedups)}, {"reps", reps}, {"seed", seed}};
  cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-fit", [&] { return toolMain(argc, argv); });
}

// fit-radius-prior: fits the top-face radius prior (radius = slope * patch size + intercept,
// patch size = the planar laser patch's size, see perception::topFacePatchSize) by least squares from labelled
// data, and writes it as a config snippet for perception.top_face.
//   --csv FILE: labelled data, lines "patch_size_m,radius_m" (a header line is allowed)
//   --sim N:    label N seeded simulated bins of standing objects instead (ground truth radius)
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "controller/config_loader.h"
#include "io/sim_scan.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "perception/patch.h"
#include "perception/pipeline.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("fit-radius-prior", "Fits the radius prior from measured radii (--csv) or simulated bins (--sim N) into a config fragment.");
  cmd.withConfig();
  std::string csv, out, json_out;
  int sims = 0;
  std::uint64_t seed = 1;
  cmd.path("--csv", csv, "radii in metres, one per line", cell::cli::PathKind::Input);
  cmd.option("--sim", sims, "simulated bins to measure", {1, 100000, false});
  cmd.option("--seed", seed, "seed of the simulated bins", {0, 9.2e18});
  cmd.path("--out", out, "the YAML fragment to write", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.path("--json", json_out, "write the fit here", cell::cli::PathKind::Output);
  cmd.excludes("--csv", "--sim");
  cmd.parse(argc, argv);
  auto common = cmd.common();

  if (csv.empty() && sims == 0) cmd.fail("give one of --csv FILE or --sim N");
  if (common.log_level.empty()) common.overrides.push_back("logging.level=warn");
  const CellConfig cfg = loadConfigOrExit(common, "fit-radius-prior");
  std::vector<std::pair<double, double>> data;  // (patch size, radius)
  if (!csv.empty()) {
    std::ifstream in(csv);
    if (!in) {
      std::fprintf(stderr, "fit-radius-prior: %s: cannot open\n", csv.c_str());
      return 2;
    }
    int line_no = 0;
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      if (line.empty() || line[0] == '#') continue;
      std::istringstream s(line);
      double a, b;
      char comma;
      if (!(s >> a >> comma >> b) || comma != ',') {
        if (line_no == 1) continue;  // header
        std::fprintf(stderr, "fit-radius-prior: %s:%d: expected patch_size_m,radius_m\n", csv.c_str(), line_no);
        return 2;
      }
      data.emplace_back(a, b);
    }
  } else {
    // Standing objects of varied radius; the label is the true radius of the object whose
    // top the planar patch lies on.
    for (int k = 0; k < sims; ++k) {
      CellConfig c = cfg;
      c.sim.mix = "pellets";
      c.sim.standing_fraction = 1.0;
      c.sim.objects = 10;
      c.sim.big_pellet_fraction = 0.5;
      c.sim.pellet_radius_m = 0.008 + 0.004 * (k % 4);
      sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
      cell.generate(seed + static_cast<uint64_t>(k));
      Rng rng(seed * 7 + static_cast<uint64_t>(k));
      const auto scan = io::simulateScan(cell, c, rng);
      perception::PerceptionInput in;
      in.cloud = &scan.cloud;
      in.bin = &c.bin;
      in.viewpoint = (c.bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1)).cast<float>();
      const auto res = perception::perceive(in, c.perception);
      for (const auto& d : res.detections) {
        if (d.kind != perception::DetectionKind::TopFace) continue;
        for (const auto& o : cell.world().objects()) {
          const Eigen::Vector3d top = o.T_B_O * Eigen::Vector3d(0, 0, o.length / 2);
          if ((d.centroid - top).norm() < 0.6 * o.radius) data.emplace_back(d.patch_size_m, o.radius);
        }
      }
    }
  }
  if (data.size() < 2) {
    std::fprintf(stderr, "fit-radius-prior: need at least two labelled samples, have %zu\n", data.size());
    return 2;
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& [x, y] : data) {
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
  }
  const double n = static_cast<double>(data.size());
  const double den = n * sxx - sx * sx;
  const double slope = std::abs(den) > 1e-18 ? (n * sxy - sx * sy) / den : 0.0;
  const double intercept = (sy - slope * sx) / n;
  double sse = 0;
  for (const auto& [x, y] : data) sse += std::pow(y - (slope * x + intercept), 2);
  const double rms = std::sqrt(sse / n);
  std::ofstream o(out);
  o << "# Fitted by fit-radius-prior from " << data.size() << " labelled top faces (rms " << rms * 1e3 << " mm)\n"
    << "# use: cell-controller --config CELL.yaml --overlay " << out << " (or paste into the config)\n"
    << "perception:\n  top_face:\n    prior_slope: " << slope << "\n    prior_intercept: " << intercept << "\n";
  if (!o.flush()) throw std::runtime_error(out + ": write failed");
  const nlohmann::json j = {{"samples", data.size()}, {"prior_slope", slope}, {"prior_intercept", intercept}, {"rms_mm", rms * 1e3}};
  if (!json_out.empty()) cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("fit-radius-prior", [&] { return toolMain(argc, argv); });
}

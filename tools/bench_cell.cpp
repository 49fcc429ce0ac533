// bench-cell: N seeded lockstep runs of the simulated cell (real RSI over loopback, mock
// sensors), each until the bin is empty or the cell gives up. Prints JSON.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "controller/cell_controller.h"
#include "controller/config_loader.h"
#include "controller/daemon.h"
#include "controller/sim_rig.h"
#include "io/synthetic_patch.h"
#include "common/cli.h"
#include "io/output_path.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("bench-cell", "Runs the simulated cell N times (lockstep) and reports picks per hour and success, as JSON.");
  cmd.withConfig();
  int runs = 10, objects = 20;
  std::string mix = "mixed", json_out;
  std::uint64_t seed0 = 1;
  cmd.option("--runs", runs, "number of bins", {1, 100000});
  cmd.option("--objects", objects, "objects per bin", {1, 200});
  cmd.choice("--mix", mix, "object mix", {"pellets", "general", "mixed"});
  cmd.option("--seed", seed0, "seed of the first bin", {0, 9.2e18});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  common.overrides.push_back("sim.lockstep=true");
  common.overrides.push_back("sim.objects=" + std::to_string(objects));
  common.overrides.push_back("sim.mix=" + mix);
  if (common.log_level.empty()) common.overrides.push_back("logging.level=warn");
  const CellConfig base = loadConfigOrExit(common, "bench-cell");

  int emptied = 0;
  uint64_t picked = 0, first_ok = 0, attempts = 0, wall = 0, transit = 0, object_hits = 0, rescans = 0, partial = 0;
  double sim_s = 0, worst_motion = 0;
  TimeBook book;
  std::vector<double> perception_ms;
  nlohmann::json per_run = nlohmann::json::array();
  const auto t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < runs; ++r) {
    CellConfig cfg = base;
    cfg.controller.journal = "/tmp/bincell_bench_cell_" + std::to_string(::getpid()) + ".jsonl";
    std::remove(cfg.controller.journal.c_str());
    const uint64_t seed = seed0 + static_cast<uint64_t>(r);
    SimRig rig(cfg);
    rig.start(seed);
    Journal journal(cfg.controller.journal);
    CellController ctl(cfg, rig.devices(), journal);
    std::atomic<bool> stop{false};
    const State s = ctl.run(stop);
    const auto& st = ctl.stats();
    int remaining = 0;
    nlohmann::json left = nlohmann::json::array();
    {
      std::lock_guard lock(rig.cell().mutex());
      remaining = rig.cell().world().presentCount();
      for (const auto& o : rig.cell().world().objects()) {
        if (!o.present) continue;
        const Eigen::Vector3d c = rig.cell().world().T_B_bin().inverse() * o.T_B_O.translation();
        left.push_back({{"kind", sim::toString(o.kind)}, {"material", sim::toString(o.material)},
                        {"radius_m", o.radius}, {"length_m", o.length}, {"centre_bin_m", {c.x(), c.y(), c.z()}},
                        {"axis_z", o.axis().z()}});
      }
    }
    // To the end state: the stop after it waits for the link to go quiet, which the endpoint
    // notices on its own time (a run's length would then depend on the machine).
    const double run_s = st.run_s;
    const auto rc = rig.counters();
    rig.stop();
    std::remove(cfg.controller.journal.c_str());
    emptied += remaining == 0 ? 1 : 0;
    picked += st.picked;
    first_ok += st.first_attempt_success;
    attempts += st.pick_attempts;
    wall += rc.wall_collisions;
    transit += rc.transit_collisions;
    object_hits += rc.object_collisions;
    rescans += st.rescans - st.partial_scans;
    partial += st.partial_scans;
    sim_s += run_s;
    worst_motion = std::max(worst_motion, st.worst_motion_vs_floor);
    book += st.time;
    perception_ms.insert(perception_ms.end(), st.perception_ms_between_picks.begin(), st.perception_ms_between_picks.end());
    per_run.push_back({{"seed", seed}, {"objects", rig.objectsTotal()}, {"picked", st.picked}, {"remaining", remaining},
                       {"attempts", st.pick_attempts}, {"rescans", st.rescans - st.partial_scans},
                       {"partial_rescans", st.partial_scans}, {"wall_collisions", rc.wall_collisions},
                       {"transit_collisions", rc.transit_collisions},
                       {"blended_motions", st.blended_motions}, {"blends_refused", st.blends_refused},
                       {"isolated_picks", st.isolated_picks}, {"planned_during_place", st.planned_during_place},
                       {"final_state", toString(s)}, {"fault", st.fault}, {"sim_s", run_s},
                       {"cycle_efficiency", run_s > 0 ? st.time.floor_s / run_s : 0.0},
                       {"worst_motion_vs_floor", st.worst_motion_vs_floor}, {"left", left}});
    std::fprintf(stderr, "bench-cell: run %d/%d seed %llu: picked %llu, %d left, %s\n", r + 1, runs,
                 static_cast<unsigned long long>(seed), static_cast<unsigned long long>(st.picked), remaining, toString(s));
  }
  const nlohmann::json j = {
      {"runs", runs},
      {"objects", objects},
      {"mix", mix},
      {"bin_emptied_rate", runs ? static_cast<double>(emptied) / runs : 0.0},
      {"first_attempt_success", picked ? static_cast<double>(first_ok) / static_cast<double>(picked) : 0.0},
      {"pick_attempts", attempts},
      {"picked", picked},
      {"wall_collisions", wall},
      {"transit_collisions", transit},
      {"object_collisions", object_hits},
      {"rescans_per_run", runs ? static_cast<double>(rescans) / runs : 0.0},  // whole-bin re-scans
      {"partial_rescans_per_run", runs ? static_cast<double>(partial) / runs : 0.0},
      {"picks_per_hour_sim", sim_s > 0 ? static_cast<double>(picked) / (sim_s / 3600.0) : 0.0},
      {"perception_ms_median_between_picks", io::median(perception_ms)},
      {"cycle_efficiency", sim_s > 0 ? book.floor_s / sim_s : 0.0},
      {"seconds_per_pick", cycleJson(book, sim_s, picked)["seconds_per_pick"]},
      {"floor_s_per_pick", picked ? book.floor_s / static_cast<double>(picked) : 0.0},
      {"worst_motion_vs_floor", worst_motion},  // the slowest single motion over its floor, of every run
      {"wall_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()},
      {"per_run", per_run}};
  cell::io::writeText(json_out, j.dump(1) + "\n");
  nlohmann::json brief = j;
  brief.erase("per_run");
  std::cout << brief.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-cell", [&] { return toolMain(argc, argv); });
}

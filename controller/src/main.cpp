// cell-controller: the bincell daemon. With the simulated backends it empties a seeded bin
// over the real RSI path (UDP loopback to the simulated robot controller) and exits.
#include <signal.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "controller/cell_controller.h"
#include "controller/config_loader.h"
#include "controller/control_socket.h"
#include "controller/daemon.h"
#include "controller/cell_rig.h"
#include "controller/telemetry_observer.h"

namespace {
std::atomic<bool> g_stop{false};
std::atomic<bool> g_pause{false};
std::atomic<int> g_signal{0};

void usage() {
  std::puts(
      "usage: cell-controller [--config FILE] [--set key.path=value]... [--log-level L]\n"
      "                       [--check-config] [--summary OUT.json] [--seed N] [--lcm-url URL]\n"
      "  --check-config   validate the configuration and exit (0 valid, 2 invalid)\n"
      "  --summary FILE   write the run summary as JSON");
}
}  // namespace

int main(int argc, char** argv) {
  cell::CommonArgs args;
  try {
    args = cell::parseCommonArgs(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cell-controller: %s\n", e.what());
    return 2;
  }
  bool check_only = false;
  std::string summary_path;
  long long seed_override = -1;
  for (std::size_t i = 0; i < args.rest.size(); ++i) {
    const std::string& a = args.rest[i];
    if (a == "--check-config") check_only = true;
    else if (a == "--summary" && i + 1 < args.rest.size()) summary_path = args.rest[++i];
    else if (a == "--seed" && i + 1 < args.rest.size()) {
      const std::string v = args.rest[++i];
      char* end = nullptr;
      errno = 0;
      seed_override = std::strtoll(v.c_str(), &end, 10);
      if (v.empty() || *end != 0 || errno != 0 || seed_override < 0) {
        std::fprintf(stderr, "cell-controller: --seed: '%s' is not a non-negative integer\n", v.c_str());
        return 2;
      }
    }
    else if (a == "--lcm-url" && i + 1 < args.rest.size()) args.overrides.push_back("telemetry.lcm_url=\"" + args.rest[++i] + "\"");
    else if (a == "--help" || a == "-h") {
      usage();
      return 0;
    } else {
      std::fprintf(stderr, "cell-controller: unknown argument '%s'\n", a.c_str());
      usage();
      return 2;
    }
  }
  const cell::CellConfig cfg = cell::loadConfigOrExit(args, "cell-controller");
  if (check_only) {
    try {
      cell::checkRigBackends(cfg);
    } catch (const cell::ConfigError& e) {
      std::fprintf(stderr, "cell-controller: configuration error: %s\n", e.what());
      return 2;
    }
    std::printf("%s: configuration is valid\n", args.config_file.empty() ? "<embedded config/sim.yaml>" : args.config_file.c_str());
    return 0;
  }
  cell::installStopSignals(g_stop, g_signal);

  const auto wall0 = std::chrono::steady_clock::now();
  const uint64_t seed = seed_override >= 0 ? static_cast<uint64_t>(seed_override) : cfg.sim.seed;
  int exit_code = 0;
  nlohmann::json summary;
  try {
    cell::Journal journal(cfg.controller.journal);
    if (journal.counters().lines > 0)
      spdlog::info("journal {}: resuming after {} picks ({} attempts)", journal.path(), journal.counters().picks,
                   journal.counters().attempts);
    std::unique_ptr<cell::CellRig> rig_ptr;
    try {
      rig_ptr = cell::makeRig(cfg);
    } catch (const cell::ConfigError& e) {
      std::fprintf(stderr, "cell-controller: configuration error: %s\n", e.what());
      return 2;
    }
    cell::CellRig& rig = *rig_ptr;
    rig.start(seed);
    const int64_t sim0 = rig.clock().nowNs();
    spdlog::info("{} (seed {})", rig.describe(), seed);
    bool ready_sent = false;
    const int total = rig.objectsTotal();
    cell::CellObserver obs;
    uint64_t picks_done = 0;
    cell::StatusBoard status(total);
    obs.on_transition = [&](cell::State from, cell::State to, const std::string& why) {
      status.set("state", cell::toString(to));
      status.set("why", why);
      status.set("paused", g_pause.load());
      if (!ready_sent && from == cell::State::WaitRobot && to == cell::State::Scan) {
        sd_notify(0, "READY=1\nSTATUS=robot link up, scanning");
        ready_sent = true;
      }
    };
    obs.on_pick = [&](const std::string&, bool ok) {
      if (!ok) return;
      ++picks_done;
      status.set("picked", picks_done);
      std::fprintf(stderr, "progress: picked %llu / %d objects\n", static_cast<unsigned long long>(picks_done), total);
      sd_notifyf(0, "STATUS=picked %llu/%d", static_cast<unsigned long long>(picks_done), total);
    };
    cell::Telemetry telemetry(cfg.telemetry);
    const auto log_events = cell::forwardLogEvents(telemetry);
    cell::CellController ctl(cfg, rig.devices(), journal, cell::telemetryObserver(telemetry, total, obs, cfg.camera.intrinsics.k));
    std::unique_ptr<cell::ControlServer> control;
    if (!cfg.controller.control_socket.empty()) {
      control = std::make_unique<cell::ControlServer>(cfg.controller.control_socket, g_pause, g_stop, [&] {
        nlohmann::json s = status.snapshot();
        s["ok"] = true;
        s["rsi"] = {{"packets", rig.endpoint().health().packets}, {"link_up", rig.endpoint().state().link_up}};
        return s.dump();
      });
      control->start();
    }
    int ticks = 0;
    cell::WatchdogFeeder feeder(cell::WatchdogFeeder::intervalFromEnvironment(),
                                {[&] { return ctl.heartbeatNs(); }, [&] { return ctl.state() != cell::State::Fault; },
                                 [&] { return g_stop.load(); },
                                 [&] {
                                   if (++ticks % 20 == 0) cell::publishRsiHealth(telemetry, rig.endpoint());
                                 }});
    feeder.start();
    const cell::State final_state = ctl.run(g_stop, &g_pause);
    if (control) control->stop();
    feeder.stop();
    if (g_signal.load() != 0) sd_notify(0, "STOPPING=1");
    const auto& st = ctl.stats();
    const double sim_s = static_cast<double>(rig.clock().nowNs() - sim0) * 1e-9;
    const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    summary = cell::runSummary(st, cell::toString(final_state), rig, sim_s, wall_s, telemetry.sent(), telemetry.dropped());
    rig.stop();
    const int remaining = summary.value("remaining_objects", -1);
    if (final_state == cell::State::Fault && !g_stop.load()) {
      exit_code = 1;  // a requested stop is not a failure
      std::fprintf(stderr, "cell-controller: fault: %s\n", st.fault.c_str());
    }
    const std::string bin = remaining < 0    ? std::string("bin state unknown")
                            : remaining == 0 ? std::string("bin empty")
                                             : "bin NOT empty (" + std::to_string(remaining) + " left)";
    const std::string of = total >= 0 ? " of " + std::to_string(total) : std::string();
    std::printf("cell-controller: %s; picked %llu%s objects in %llu attempts, %llu rescans, %s, %.1f s simulated, %.1f s wall\n",
                final_state == cell::State::Done ? "done" : "stopped", static_cast<unsigned long long>(st.picked), of.c_str(),
                static_cast<unsigned long long>(st.pick_attempts), static_cast<unsigned long long>(st.rescans), bin.c_str(), sim_s,
                summary["wall_duration_s"].get<double>());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cell-controller: %s\n", e.what());
    return 1;
  }
  if (!summary_path.empty()) {
    std::ofstream out(summary_path);
    out << summary.dump(1) << "\n";
  }
  return exit_code;
}

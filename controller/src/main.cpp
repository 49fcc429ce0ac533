// cell-controller: the bincell daemon. With the simulated backends it empties a seeded bin
// over the real RSI path (UDP loopback to the simulated robot controller) and exits.
#include <signal.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include <algorithm>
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
#include "controller/cell_rig.h"
#include "controller/telemetry_observer.h"

namespace {
std::atomic<bool> g_stop{false};
std::atomic<bool> g_pause{false};
std::atomic<int> g_signal{0};

void onSignal(int sig) {
  g_signal.store(sig);
  g_stop.store(true);
}

void usage() {
  std::puts(
      "usage: cell-controller [--config FILE] [--set key.path=value]... [--log-level L]\n"
      "                       [--check-config] [--summary OUT.json] [--seed N] [--lcm-url URL]\n"
      "  --check-config   validate the configuration and exit (0 valid, 2 invalid)\n"
      "  --summary FILE   write the run summary as JSON");
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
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
    else if (a == "--seed" && i + 1 < args.rest.size()) seed_override = std::stoll(args.rest[++i]);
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
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);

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
    uint64_t watchdog_usec = 0;
    const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0;
    auto last_ping = std::chrono::steady_clock::now();
    bool ready_sent = false;
    const int total = rig.objectsTotal();
    cell::CellObserver obs;
    uint64_t picks_done = 0;
    std::mutex status_mutex;
    nlohmann::json status = {{"state", "Init"}, {"picked", 0}, {"objects", total}};
    obs.on_transition = [&](cell::State from, cell::State to, const std::string& why) {
      {
        std::lock_guard<std::mutex> lock(status_mutex);
        status["state"] = cell::toString(to);
        status["why"] = why;
        status["paused"] = g_pause.load();
      }
      if (!ready_sent && from == cell::State::WaitRobot && to == cell::State::Scan) {
        sd_notify(0, "READY=1\nSTATUS=robot link up, scanning");
        ready_sent = true;
      }
    };
    obs.on_pick = [&](const std::string&, bool ok) {
      if (!ok) return;
      ++picks_done;
      {
        std::lock_guard<std::mutex> lock(status_mutex);
        status["picked"] = picks_done;
      }
      std::fprintf(stderr, "progress: picked %llu / %d objects\n", static_cast<unsigned long long>(picks_done), total);
      sd_notifyf(0, "STATUS=picked %llu/%d", static_cast<unsigned long long>(picks_done), total);
    };
    cell::Telemetry telemetry(cfg.telemetry);
    const auto log_events = cell::forwardLogEvents(telemetry);
    cell::CellController ctl(cfg, rig.devices(), journal, cell::telemetryObserver(telemetry, total, obs, cfg.camera.intrinsics.k));
    std::unique_ptr<cell::ControlServer> control;
    if (!cfg.controller.control_socket.empty()) {
      control = std::make_unique<cell::ControlServer>(cfg.controller.control_socket, g_pause, g_stop, [&] {
        std::lock_guard<std::mutex> lock(status_mutex);
        nlohmann::json s = status;
        s["ok"] = true;
        s["rsi"] = {{"packets", rig.endpoint().health().packets}, {"link_up", rig.endpoint().state().link_up}};
        return s.dump();
      });
      control->start();
    }
    // The watchdog feeder: the only thread that pings, and only while the state-machine loop
    // shows a recent heartbeat and is not faulted (a hung loop stops the pings).
    std::atomic<bool> done{false};
    int ticks = 0;
    std::thread feeder([&] {
      while (!done.load()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        if (g_stop.load()) sd_notify(0, "STOPPING=1");
        if (++ticks % 20 == 0) cell::publishRsiHealth(telemetry, rig.endpoint());
        const int64_t since_beat_ns = cell::steadyClock().nowNs() - ctl.heartbeatNs();
        const bool alive = since_beat_ns < static_cast<int64_t>(watchdog_usec) * 750;  // 3/4 of the interval
        if (watchdog && alive && ctl.state() != cell::State::Fault &&
            std::chrono::steady_clock::now() - last_ping > std::chrono::microseconds(watchdog_usec / 2)) {
          sd_notify(0, "WATCHDOG=1");
          last_ping = std::chrono::steady_clock::now();
        }
      }
    });
    const cell::State final_state = ctl.run(g_stop, &g_pause);
    if (control) control->stop();
    done.store(true);
    feeder.join();
    if (g_signal.load() != 0) sd_notify(0, "STOPPING=1");
    const auto& st = ctl.stats();
    const auto h = rig.endpoint().health();
    const double sim_s = static_cast<double>(rig.clock().nowNs() - sim0) * 1e-9;
    summary = {{"picked", st.picked},
               {"pick_attempts", st.pick_attempts},
               {"failed_picks", st.failed_picks},
               {"first_attempt_success", st.first_attempt_success},
               {"rescans", st.rescans},
               {"complementary_scans", st.complementary_scans},
               {"scans", st.scans},
               {"scan_failures", st.scan_failures},
               {"disturbances_detected", st.disturbances_detected},
               {"skipped_unreachable", st.skipped_unreachable},
               {"skipped_kinematics", st.skipped_kinematics},
               {"final_state", cell::toString(final_state)},
               {"telemetry", {{"sent", telemetry.sent()}, {"dropped", telemetry.dropped()}}},
               {"fault", st.fault},
               {"sim_duration_s", sim_s},
               {"wall_duration_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count()},
               {"perception_ms_median_between_picks", median(st.perception_ms_between_picks)},
               {"rsi",
                {{"cycles", h.packets},
                 {"answered", h.answered},
                 {"max_reply_us", static_cast<double>(h.max_reply_ns) * 1e-3},
                 {"parse_errors", h.parse_errors}}}};
    rig.report(summary);
    if (summary.contains("rsi_late_answers")) summary["rsi"]["late_answers"] = summary["rsi_late_answers"];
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

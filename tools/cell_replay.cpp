// cell-replay: reads an LCM log of the cell's telemetry (recorded with lcm-logger), prints a
// per-pick table and summary statistics, and with --plots writes PNG figures.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <lcm/lcm-cpp.hpp>

#include "common/cli.h"
#include "controller/config_loader.h"
#include "io/output_path.h"
#include "io/plot.h"
#include "monitor/telemetry_model.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("cell-replay", "Reads an LCM log of the cell's telemetry (lcm-logger), prints a per-pick table and summary, and writes JSON and plots.");
  cmd.withConfig();
  std::string log_path, json_out, plots, prefix;
  cmd.positional("LOG", log_path, "the LCM log file", cell::cli::PathKind::Input);
  cmd.path("--json", json_out, "write the per-pick table and summary here", cell::cli::PathKind::Output);
  cmd.path("--plots", plots, "write PNG plots into this folder", cell::cli::PathKind::OutputDir);
  cmd.option("--prefix", prefix, "channel prefix (default: telemetry.channel_prefix)");
  cmd.parse(argc, argv);
  const CellConfig cfg = loadConfigOrExit(cmd.common(), "cell-replay");
  if (!cmd.given("--prefix")) prefix = cfg.telemetry.channel_prefix;
  const std::vector<std::string> pos{log_path};
  lcm::LogFile log(log_path, "r");
  if (!log.good()) throw cli::UsageError(log_path + ": cannot open the log");
  monitor::TelemetryModel model(prefix);
  uint64_t events = 0, foreign = 0;
  long read_to = 0;  // where the last whole event ended
  for (const lcm::LogEvent* e = log.readNextEvent(); e; e = log.readNextEvent()) {
    ++events;
    read_to = std::ftell(log.getFilePtr());
    if (!model.feed(e->channel, e->data, e->datalen)) ++foreign;  // LCM_SELF_TEST and other channels
  }
  // A log that ends inside an event (the logger killed mid-write) is read up to its last whole one.
  std::fseek(log.getFilePtr(), 0, SEEK_END);
  const long size = std::ftell(log.getFilePtr());
  if (events == 0) throw cli::UsageError(log_path + ": no LCM events in it (is it an lcm-logger file?)");
  if (events == foreign)
    throw cli::UsageError(log_path + ": " + std::to_string(events) + " LCM events, none on " + prefix + "* channels");
  if (read_to < size)
    std::fprintf(stderr, "cell-replay: %s: the log is cut after %llu events (%ld bytes not read)\n", log_path.c_str(),
                 static_cast<unsigned long long>(events), size - read_to);
  nlohmann::json j = model.summaryJson();
  j["log"] = {{"path", pos[0]}, {"events", events}, {"other_channels", foreign}};
  std::printf("%4s %9s %-9s %-7s %8s %8s %7s\n", "pick", "t [s]", "kind", "result", "r [mm]", "attempts", "pick s");
  for (const auto& r : j["picks"])
    std::printf("%4d %9.1f %-9s %-7s %8.1f %8d %7.2f\n", r["n"].get<int>(), r["t_s"].get<double>(), r["kind"].get<std::string>().c_str(),
                r["success"].get<bool>() ? "ok" : "FAILED", r["radius_m"].get<double>() * 1e3, r["attempts"].get<int>(),
                r["pick_s"].get<double>());
  const auto& s = j["summary"];
  std::printf("%d of %d picks succeeded (%.1f %%), median cycle %.2f s, median pick %.2f s, RSI max reply %.0f us, late %lld, link drops %d\n",
              s["succeeded"].get<int>(), s["attempted"].get<int>(), 100.0 * s["success_rate"].get<double>(), s["cycle_s_median"].get<double>(),
              s["pick_s_median"].get<double>(), s["rsi_max_reply_us"].get<double>(), static_cast<long long>(s["rsi_late_seen"].get<int64_t>()),
              s["rsi_link_drops"].get<int>());
  if (!plots.empty()) {
    std::vector<double> cycle, t_ok, rate;
    int ok = 0;
    int64_t prev = 0;
    const int64_t t0 = model.picks.empty() ? 0 : model.picks.front().utime;
    for (std::size_t i = 0; i < model.picks.size(); ++i) {
      const auto& p = model.picks[i];
      ok += p.success ? 1 : 0;
      t_ok.push_back(static_cast<double>(p.utime - t0) * 1e-6);
      rate.push_back(static_cast<double>(ok) / static_cast<double>(i + 1));
      if (p.success) {
        if (prev) cycle.push_back(static_cast<double>(p.utime - prev) * 1e-6);
        prev = p.utime;
      }
    }
    io::Series lat{"max reply [us]", {}, {}}, p99{"p99 reply [us]", {}, {}};
    const int64_t r0 = model.rsi.empty() ? 0 : model.rsi.front().utime;
    for (const auto& r : model.rsi) {
      lat.x.push_back(static_cast<double>(r.utime - r0) * 1e-6);
      lat.y.push_back(r.max_reply_us);
      p99.x.push_back(lat.x.back());
      p99.y.push_back(r.p99_reply_us);
    }
    try {
      std::filesystem::create_directories(plots);
      io::histogram(plots + "/cycle_time_hist.png", "time between successful picks", "s", cycle, 20);
      io::linePlot(plots + "/pick_success.png", "pick success over time", "t [s]", "success rate", {{"cumulative", t_ok, rate}});
      io::linePlot(plots + "/rsi_latency.png", "RSI reply latency", "t [s]", "us", {lat, p99});
    } catch (const std::exception& e) {
      std::fprintf(stderr, "cell-replay: %s\n", e.what());
      return 1;
    }
    j["plots"] = {plots + "/cycle_time_hist.png", plots + "/pick_success.png", plots + "/rsi_latency.png"};
  }
  if (!json_out.empty()) io::writeText(json_out, j.dump(1) + "\n");
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-replay", [&] { return toolMain(argc, argv); });
}

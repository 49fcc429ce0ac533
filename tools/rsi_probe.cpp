// rsi-probe: commissioning tool. Runs the RSI endpoint holding position (zero correction)
// against a real or simulated robot, prints live statistics every second and a JSON report.
// A robot whose config sends only axis data (no RIst) is answered all the same; the missing
// elements are reported.
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

#include "controller/config_loader.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "kuka_rsi/rsi_endpoint.h"

using namespace cell;

namespace {
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop.store(true); }
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("rsi-probe", "Commissioning check of the robot link: answers the robot controller for S seconds and reports, as JSON.");
  cmd.withConfig();
  std::string listen, robot, mode, json_out;
  double duration = 10;
  cmd.option("--listen", listen, "listen on IPv4:PORT (default: rsi.listen_address:listen_port)");
  cmd.option("--robot", robot, "the robot controller's IPv4 address (default: rsi.robot_address)");
  cmd.choice("--mode", mode, "correction mode", {"cartesian", "axis"});
  cmd.option("--duration", duration, "seconds to run", {0.01, 86400});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  if (!listen.empty()) {
    std::string address;
    int port = 0;
    if (const std::string why = cell::cli::splitAddressPort(listen, address, port); !why.empty()) cmd.fail("--listen: " + why);
    common.overrides.push_back("rsi.listen_address=" + address);
    common.overrides.push_back("rsi.listen_port=" + std::to_string(port));
  }
  if (!robot.empty() && !cell::cli::isIpv4(robot)) cmd.fail("--robot: '" + robot + "' is not a numeric IPv4 address");
  if (!robot.empty()) common.overrides.push_back("rsi.robot_address=" + robot);
  if (!mode.empty()) common.overrides.push_back("rsi.mode=" + mode);  // the tag follows the mode unless set
  const CellConfig cfg = loadConfigOrExit(common, "rsi-probe");
  signal(SIGINT, onSignal);
  signal(SIGTERM, onSignal);
  rsi::RsiEndpoint ep(cfg.rsi, steadyClock());
  try {
    ep.start();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rsi-probe: %s\n", e.what());
    return 2;
  }
  std::fprintf(stderr, "rsi-probe: listening on %s:%d for %s, holding position (%s)\n", cfg.rsi.listen_address.c_str(),
               ep.port(), cfg.rsi.robot_address.c_str(), ep.schedulingReport().c_str());
  std::vector<double> jitter_us;  // |inter-arrival - cycle| per packet
  const double cycle_us = cfg.rsi.cycle_ms * 1e3;
  int64_t prev_rx = 0;
  const auto t0 = std::chrono::steady_clock::now();
  auto next_print = t0 + std::chrono::seconds(1);
  rsi::CycleSample cs;
  while (!g_stop.load() && std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(duration)) {
    while (ep.popCycle(cs)) {
      if (prev_rx) jitter_us.push_back(std::abs(static_cast<double>(cs.rx_ns - prev_rx) * 1e-3 - cycle_us));
      prev_rx = cs.rx_ns;
    }
    if (std::chrono::steady_clock::now() >= next_print) {
      const auto h = ep.health();
      std::fprintf(stderr, "rsi-probe: packets %llu answered %llu parse errors %llu foreign %llu late %llu link %s\n",
                   static_cast<unsigned long long>(h.packets), static_cast<unsigned long long>(h.answered),
                   static_cast<unsigned long long>(h.parse_errors), static_cast<unsigned long long>(h.dropped_foreign),
                   static_cast<unsigned long long>(h.late_seen), ep.state().link_up ? "up" : "down");
      next_print += std::chrono::seconds(1);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const auto h = ep.health();
  ep.stop();
  std::sort(jitter_us.begin(), jitter_us.end());
  auto q = [&](double p) {
    return jitter_us.empty() ? 0.0 : jitter_us[std::min(jitter_us.size() - 1, static_cast<std::size_t>(p * static_cast<double>(jitter_us.size())))];
  };
  nlohmann::json missing = nlohmann::json::array();
  if (h.missing_rist > 0) missing.push_back("RIst");
  if (h.missing_axis > 0) missing.push_back("AIPos");
  const nlohmann::json j = {{"mode", toString(cfg.rsi.mode)},
                            {"correction_tag", cfg.rsi.correctionTag()},
                            {"packets", h.packets},
                            {"answered", h.answered},
                            {"ipoc_errors", h.ipoc_gaps + h.duplicates},
                            {"parse_errors", h.parse_errors},
                            {"dropped_foreign", h.dropped_foreign},
                            {"bad_values", h.bad_values},
                            {"hold_reason", rsi::toString(ep.state().hold_reason)},
                            {"late_seen", h.late_seen},
                            {"max_gap_ms", static_cast<double>(h.max_gap_ns) * 1e-6},
                            {"jitter_us", {{"p50", q(0.5)}, {"p99", q(0.99)}, {"max", jitter_us.empty() ? 0.0 : jitter_us.back()}}},
                            {"missing_elements", missing},
                            {"packets_without_rist", h.missing_rist},
                            {"max_reply_us", static_cast<double>(h.max_reply_ns) * 1e-3},
                            {"standby_answered", h.standby_answered},
                            {"covered", h.covered},
                            {"scheduling", ep.schedulingReport()}};
  cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("rsi-probe", [&] { return toolMain(argc, argv); });
}

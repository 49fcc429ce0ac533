// mock-krc: the simulated KUKA robot controller as a program, for commissioning the PC side
// without a robot (e.g. against rsi-probe or cell-controller) over loopback.
#include <signal.h>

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
#include "kuka_rsi/sim_robot.h"

using namespace cell;

namespace {
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop.store(true); }
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("mock-krc", "A mock KUKA robot controller: sends <Rob> packets to an RSI server and checks every answer.");
  cmd.withConfig();
  std::string target, replay, json_out;
  double cycle_ms = 0;
  std::uint64_t cycles = 0;
  cmd.option("--target", target, "the RSI server, IPv4:PORT (default: the config's rsi.listen_address:listen_port)");
  cmd.option("--cycle-ms", cycle_ms, "the cycle, 4 or 12 ms (default: rsi.cycle_ms)", {4, 12, false});
  cmd.option("--cycles", cycles, "packets to send (default: until stopped)", {1, 1e12, false});
  cmd.path("--replay", replay, "one captured <Rob> packet per line, sent at the cycle rate", cell::cli::PathKind::Input);
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output);
  cmd.parse(argc, argv);
  if (cmd.given("--cycle-ms") && cycle_ms != 4 && cycle_ms != 12) cmd.fail("--cycle-ms: " + std::to_string(cycle_ms) + " is not 4 or 12");
  auto common = cmd.common();

  const CellConfig cfg = loadConfigOrExit(common, "mock-krc");
  SimRobotConfig rc = cfg.sim_robot;
  if (!target.empty()) {
    if (const std::string why = cell::cli::splitAddressPort(target, rc.target_address, rc.target_port); !why.empty())
      cmd.fail("--target: " + why);
  }
  if (rc.target_address != "127.0.0.1" && rc.target_address.rfind("127.", 0) != 0) {
    std::fprintf(stderr, "mock-krc: the simulated robot talks to loopback addresses only\n");
    return 2;
  }
  if (cycle_ms > 0) rc.cycle_ms = cycle_ms;
  rsi::SimRobotController robot(rc, cfg.rsi, nullptr);
  if (!replay.empty()) {
    std::ifstream in(replay);
    if (!in) {
      std::fprintf(stderr, "mock-krc: %s: cannot open\n", replay.c_str());
      return 2;
    }
    std::vector<std::string> packets;
    for (std::string l; std::getline(in, l);)
      if (!l.empty()) packets.push_back(l);
    robot.setReplay(std::move(packets));
  }
  signal(SIGINT, onSignal);
  signal(SIGTERM, onSignal);
  robot.start(cycles);
  while (robot.running() && !g_stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  robot.shutdown();
  robot.join();
  const auto st = robot.stats();
  const nlohmann::json j = {{"cycles", st.cycles}, {"answers", st.answers}, {"late", st.late}, {"wrong_ipoc", st.wrong_ipoc},
                            {"corrections_missing", st.corrections_missing}, {"mode", toString(cfg.rsi.mode)},
                            {"max_reply_us", static_cast<double>(st.max_reply_ns) * 1e-3},
                            {"late_sends", st.late_sends}, {"max_send_delay_us", static_cast<double>(st.max_send_delay_ns) * 1e-3},
                            {"stop", rsi::toString(robot.stopReason())}};
  if (!json_out.empty()) cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return robot.stopReason() == rsi::SimRobotStop::RsiTimeout ? 1 : 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("mock-krc", [&] { return toolMain(argc, argv); });
}

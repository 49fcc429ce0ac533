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
#include "io/tool_args.h"
#include "kuka_rsi/sim_robot.h"

using namespace cell;

namespace {
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop.store(true); }
}  // namespace

int main(int argc, char** argv) {
  auto common = parseCommonArgs(argc, argv);
  io::ToolArgs args("mock-krc", common.rest,
                    "usage: mock-krc [--config FILE] [--set k=v]... [--target ADDR:PORT] [--cycle-ms 4|12] [--cycles N] "
                    "[--replay FILE] [--json OUT]\n  --replay: one captured <Rob> packet per line, sent at the cycle rate");
  const std::string target = args.value("--target");
  const double cycle_ms = args.number("--cycle-ms", 0);
  const auto cycles = static_cast<uint64_t>(args.integer("--cycles", 0));
  const std::string replay = args.value("--replay");
  const std::string json_out = args.value("--json");
  args.finish();
  const CellConfig cfg = loadConfigOrExit(common, "mock-krc");
  SimRobotConfig rc = cfg.sim_robot;
  if (!target.empty()) {
    const auto colon = target.rfind(':');
    if (colon == std::string::npos) args.die("--target expects ADDR:PORT");
    rc.target_address = target.substr(0, colon);
    rc.target_port = std::atoi(target.c_str() + colon + 1);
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
  if (!json_out.empty()) std::ofstream(json_out) << j.dump(1) << "\n";
  std::cout << j.dump(1) << std::endl;
  return robot.stopReason() == rsi::SimRobotStop::RsiTimeout ? 1 : 0;
}

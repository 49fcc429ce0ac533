// cell-monitor --once and cell-snapshot over LCM udpm multicast. Labelled netns: tools/test.sh
// runs it inside a private network namespace with only loopback (unshare -n), so nothing
// leaves this machine; outside one it refuses to send.
#include <catch2/catch.hpp>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "telemetry_script.h"

namespace {
// /proc/net/dev lists the interfaces of this process's network namespace (/sys may not).
bool onlyLoopback() {
  std::ifstream in("/proc/net/dev");
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;  // the two header lines
    std::string name = line.substr(0, colon);
    name.erase(0, name.find_first_not_of(' '));
    if (name != "lo") return false;
    ++n;
  }
  return n == 1;
}
}  // namespace

TEST_CASE("cell-monitor --once and cell-snapshot over udpm in a private network namespace") {
  REQUIRE(onlyLoopback());  // never multicast on a real network
  const std::string url = "udpm://239.255.76.67:7667?ttl=0";
  lcm::LCM bus(url);
  REQUIRE(bus.good());
  std::atomic<bool> done{false};
  std::thread publisher([&] {
    const auto script = cell::test::scriptedTelemetry();
    const auto t0 = std::chrono::steady_clock::now();
    while (!done.load() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(20)) {
      for (const auto& [ch, bytes] : script) bus.publish(ch, bytes.data(), static_cast<unsigned>(bytes.size()));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  const std::string out = "/tmp/bincell_monitor_once_" + std::to_string(::getpid()) + ".json";
  const std::string bin = BINCELL_BIN_DIR;
  const int rc = std::system((bin + "/cell-monitor --lcm-url '" + url + "' --once --json " + out + " --timeout 10 >/dev/null 2>&1").c_str());
  const std::string snap = "/tmp/bincell_snapshot_udpm_" + std::to_string(::getpid());
  const int rc2 = std::system((bin + "/cell-snapshot --lcm-url '" + url + "' --out " + snap + " --timeout 10 >/dev/null 2>&1").c_str());
  done.store(true);
  publisher.join();
  REQUIRE(WEXITSTATUS(rc) == 0);
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str());
  CHECK(j.contains("state"));
  CHECK(j["rsi"]["p99_reply_us"].get<double>() == 256.0);
  CHECK(j["detections"].size() == 2);
  CHECK(j["stage_ms"].contains("fit"));
  CHECK(WEXITSTATUS(rc2) == 0);
  CHECK(std::filesystem::exists(snap + "/camera.png"));
  CHECK(std::filesystem::exists(snap + "/top.png"));
}

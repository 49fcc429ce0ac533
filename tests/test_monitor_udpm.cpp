// cell-monitor --once and cell-snapshot over LCM udpm multicast. Labelled netns: tools/test.sh
// runs it inside a private network namespace with only loopback (unshare -n), so nothing
// leaves this machine; outside one it refuses to send.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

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

TEST_CASE("cell-monitor --once at any moment of a real daemon's run, and a clear refusal after it") {
  REQUIRE(onlyLoopback());
  const std::string url = "udpm://239.255.76.67:7667?ttl=0";
  const std::string bin = BINCELL_BIN_DIR;
  const std::string journal = "/tmp/bincell_udpm_journal_" + std::to_string(::getpid()) + ".jsonl";
  std::remove(journal.c_str());
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string cfg = BINCELL_SOURCE_DIR "/tests/data/cell_test.yaml";
    const std::string jset = "controller.journal=" + journal;
    execl((bin + "/cell-controller").c_str(), "cell-controller", "--config", cfg.c_str(), "--lcm-url", url.c_str(), "--set",
          "sim.lockstep=false", "--set", "sim.objects=3", "--set", jset.c_str(), "--log-level", "warn", static_cast<char*>(nullptr));
    _exit(127);
  }
  REQUIRE(pid > 0);
  // Right away: the daemon repeats its state and RSI health every second, so a status comes
  // whatever it is doing.
  const std::string out = "/tmp/bincell_monitor_live_" + std::to_string(::getpid()) + ".json";
  const int rc = std::system((bin + "/cell-monitor --lcm-url '" + url + "' --once --json " + out + " --timeout 20 >/dev/null 2>&1").c_str());
  int status = 0;
  const bool still_running = waitpid(pid, &status, WNOHANG) == 0;
  CHECK(WEXITSTATUS(rc) == 0);
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str().empty() ? "{}" : ss.str());
  CHECK(j.contains("state"));
  CHECK(j.contains("rsi"));
  CHECK(j.value("telemetry_silent_s", -1.0) >= 0.0);  // live: something arrived (how recently is the scheduler's)
  // The run ends (stopped here if it still goes on); then nothing answers: exit 1, one line.
  if (still_running) {
    kill(pid, SIGTERM);
    waitpid(pid, &status, 0);
  }
  const int after = std::system((bin + "/cell-monitor --lcm-url '" + url + "' --once --json " + out + " --timeout 2 >/dev/null 2>&1").c_str());
  CHECK(WEXITSTATUS(after) == 1);
  std::remove(journal.c_str());
}

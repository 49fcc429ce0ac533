#include <catch2/catch.hpp>
#include <array>
#include <map>
#include <cmath>
#include <limits>
#include <vector>
#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <poll.h>
#include <unistd.h>
#include <chrono>
#include <thread>

#include "common/rng.h"
#include "kuka_rsi/rsi_endpoint.h"
#include "kuka_rsi/sim_robot.h"
#include "rsi_peer.h"

using namespace cell;
using namespace cell::rsi;
using cell::test::between;
using cell::test::RsiPeer;

namespace {
RsiConfig testConfig() {
  RsiConfig c;
  c.listen_port = 0;
  c.lock_memory = false;
  c.rt_priority = 0;
  c.link_timeout_ms = 60;
  return c;
}
void waitFor(const std::function<bool()>& cond, int ms = 2000) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!cond() && std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(ms))
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

// An endpoint and the simulated robot on one virtual clock, the robot's start pose latched.
struct LockstepPair {
  ManualClock clock{0};
  RsiEndpoint ep{testConfig(), clock};
  SimRobotController robot;
  // Starts the endpoint (the robot needs its port) and returns the robot's config.
  static SimRobotConfig startEndpoint(RsiEndpoint& ep) {
    ep.start();
    SimRobotConfig rc;
    rc.target_port = ep.port();
    return rc;
  }
  LockstepPair() : robot(startEndpoint(ep), testConfig(), &clock) {
    robot.start();
    waitFor([&] { return ep.state().have_start; });
  }
};
}  // namespace

TEST_CASE("Every packet gets exactly one answer echoing its IPOC") {
  RsiEndpoint ep(testConfig(), steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  int echoed = 0;
  for (unsigned long long i = 0; i < 300; ++i) {
    const unsigned long long ipoc = 4815162342ull + 4 * i;
    peer.send(RsiPeer::rob(ipoc));
    const std::string a = peer.recv(100);
    if (between(a, "<IPOC>", "</IPOC>") == std::to_string(ipoc)) ++echoed;
    REQUIRE(a.rfind("<Sen Type=\"ImFree\">", 0) == 0);
  }
  CHECK(echoed == 300);
  CHECK(peer.recv(20).empty());  // nothing more than one answer per packet
  waitFor([&] { return ep.health().answered == 300; });
  const auto h = ep.health();
  CHECK(h.packets == 300);
  CHECK(h.answered == 300);
  CHECK(h.ipoc_gaps == 0);
  CHECK(h.parse_errors == 0);
}

TEST_CASE("Packets from another address are dropped and counted") {
  RsiConfig c = testConfig();
  c.robot_address = "127.0.0.2";  // the robot is expected elsewhere; our peer sends from 127.0.0.1
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  for (int i = 0; i < 20; ++i) peer.send(RsiPeer::rob(100 + static_cast<unsigned long long>(i)));
  CHECK(peer.recv(100).empty());
  waitFor([&] { return ep.health().dropped_foreign == 20; });
  CHECK(ep.health().dropped_foreign == 20);
  CHECK(ep.health().answered == 0);
  CHECK(ep.health().packets == 0);
}

TEST_CASE("After the first valid packet only the robot's port is answered - a flood is drained a bounded batch at a time") {
  RsiConfig c = testConfig();
  c.link_timeout_ms = 5000;  // the stall below is not a lost link
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer robot(ep.port()), other(ep.port());  // the same address, two ports
  robot.send(RsiPeer::rob(100));
  REQUIRE(between(robot.recv(500), "<IPOC>", "</IPOC>") == "100");
  // Another process on the robot's address: never answered, never sets anything, counted.
  for (unsigned long long i = 0; i < 5; ++i) other.send(RsiPeer::rob(200 + i, 900));
  CHECK(other.recv(100).empty());
  waitFor([&] { return ep.health().dropped_foreign == 5; });
  CHECK(ep.health().dropped_foreign == 5);
  CHECK(ep.state().actual[0] == Approx(500));
  robot.send(RsiPeer::rob(104));
  CHECK(between(robot.recv(500), "<IPOC>", "</IPOC>") == "104");
  // A flood queued while the RSI thread is held up (an injected 300 ms stall in the next cycle):
  // each turn drains at most kMaxDrain datagrams, and the robot's next packet is answered.
  ep.injectStall(1, 300000);
  robot.send(RsiPeer::rob(108));
  const auto t0 = std::chrono::steady_clock::now();
  constexpr int kFlood = 2 * kMaxDrain + 10;  // within the socket buffer: nothing lost in the kernel
  for (int i = 0; i < kFlood; ++i) other.send(RsiPeer::rob(300 + static_cast<unsigned long long>(i)));
  const bool queued_in_stall = std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(250);
  robot.send(RsiPeer::rob(112));
  std::string last;
  for (std::string a = robot.recv(1000); !a.empty(); a = robot.recv(200)) last = a;
  CHECK(between(last, "<IPOC>", "</IPOC>") == "112");
  waitFor([&] { return ep.health().dropped_foreign == 5 + kFlood; });
  CHECK(ep.health().dropped_foreign == 5 + kFlood);
  CHECK(other.recv(50).empty());
  if (queued_in_stall) CHECK(ep.health().drain_bounded >= 1);  // they were all queued at once
  // After a lost link, a robot that comes back from another port starts a new session.
  waitFor([&] { return !ep.state().link_up; }, 7000);
  REQUIRE_FALSE(ep.state().link_up);
  other.send(RsiPeer::rob(500, 650));
  CHECK(between(other.recv(500), "<IPOC>", "</IPOC>") == "500");
  CHECK(ep.state().start[0] == Approx(650));
}

TEST_CASE("Duplicated and reordered packets: each answered with its own IPOC / gaps counted - bursts answer the newest") {
  RsiEndpoint ep(testConfig(), steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  std::vector<std::string> answers;
  for (unsigned long long ipoc : {100ull, 104ull, 104ull, 112ull, 108ull}) {
    peer.send(RsiPeer::rob(ipoc));
    answers.push_back(peer.recv(100));
    CHECK(between(answers.back(), "<IPOC>", "</IPOC>") == std::to_string(ipoc));
  }
  CHECK(answers[2] == answers[1]);  // the duplicate gets the same answer
  // Health is published just after each answer is sent: wait for the fifth.
  waitFor([&] { return ep.health().answered == 5; });
  CHECK(ep.health().duplicates == 1);  // answered again, not recomputed
  CHECK(ep.health().ipoc_gaps >= 2);   // the skip and the step back
  // A burst: the endpoint drains the socket and answers only the newest of what was queued.
  const uint64_t before = ep.health().answered;
  for (unsigned long long i = 0; i < 50; ++i) peer.send(RsiPeer::rob(1000 + 4 * i));
  std::string last;
  for (std::string a = peer.recv(100); !a.empty(); a = peer.recv(50)) last = a;
  CHECK(between(last, "<IPOC>", "</IPOC>") == "1196");
  waitFor([&] { return ep.health().packets >= 55; });
  const auto h = ep.health();
  CHECK(h.answered - before + h.stale_skipped == 50);
}

TEST_CASE("Late answers reported by the robot are counted - parse errors with an IPOC are still answered") {
  RsiEndpoint ep(testConfig(), steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  peer.send(RsiPeer::rob(1, 500, 0));
  peer.recv(100);
  peer.send(RsiPeer::rob(5, 500, 3));
  peer.recv(100);
  waitFor([&] { return ep.health().late_seen == 1; });
  CHECK(ep.health().late_seen == 1);
  CHECK(ep.health().max_delay == 3);
  peer.send("<Rob><RIst X=\"oops\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/><IPOC>9</IPOC></Rob>");
  // The IPOC comes after the bad number, so the parser stops before it: nothing to echo.
  CHECK(peer.recv(50).empty());
  peer.send("<Rob><IPOC>13</IPOC><RIst X=\"oops\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/></Rob>");
  CHECK(between(peer.recv(100), "<IPOC>", "</IPOC>") == "13");
  waitFor([&] { return ep.health().parse_errors == 2; });
  CHECK(ep.health().parse_errors == 2);
  CHECK(ep.health().parse_result[static_cast<int>(ParseResult::BadNumber)] == 2);
}

TEST_CASE("Axis-only robot config: answered / holding position / missing RIst reported - AK tag") {
  RsiConfig c = testConfig();
  c.mode = RsiMode::Axis;
  c.correction_tag = "AK";
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  for (unsigned long long i = 0; i < 10; ++i) {
    peer.send(RsiPeer::rob(800004 + i, 0, 1, false));
    const std::string a = peer.recv(100);
    CHECK(a.find("<AK A1=\"0.000000\"") != std::string::npos);
    CHECK(between(a, "<IPOC>", "</IPOC>") == std::to_string(800004 + i));
  }
  waitFor([&] { return ep.health().answered == 10; });
  CHECK(ep.health().missing_rist == 10);
  CHECK(ep.health().answered == 10);
}

TEST_CASE("Motion: a trajectory is streamed as absolute corrections within the step limit") {
  RsiConfig c = testConfig();
  c.limits.max_step_mm = 0.5;
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  peer.send(RsiPeer::rob(1, 500));
  peer.recv(100);
  const Pose target = poseFromKuka({520, 0, 700, 0, 0, 180});
  REQUIRE(ep.sendTrajectory(&target, 1) != 0);
  double prev = 0, x = 0, max_step = 0;
  for (unsigned long long i = 2; i < 400 && !(ep.state().trajectory_done && std::abs(x - 20) < 1e-6); ++i) {
    peer.send(RsiPeer::rob(i, 500 + x));
    const std::string a = peer.recv(100);
    x = std::stod(between(a, "X=\"", "\""));
    max_step = std::max(max_step, std::abs(x - prev));
    prev = x;
    std::this_thread::sleep_for(std::chrono::milliseconds(4));
  }
  CHECK(x == Approx(20.0).margin(1e-6));  // 20 mm in +X, relative to the start pose
  CHECK(max_step <= 0.5 + 1e-9);
  CHECK(ep.state().trajectory_done);
  CHECK(ep.health().clamped_steps == 0);  // planned below the step limit: the clamp only guards
  // Targets that are not finite, or outside the workspace box, are refused with the reason.
  Pose bad = target;
  bad.translation().x() = std::numeric_limits<double>::infinity();
  CHECK(ep.sendTrajectory(&bad, 1) == 0);
  CHECK(ep.lastRefusal().find("not finite") != std::string::npos);
  bad.translation().x() = 1e300;
  CHECK(ep.sendTrajectory(&bad, 1) == 0);
  CHECK(ep.lastRefusal().find("outside the workspace box") != std::string::npos);
  bad.translation().x() = 1.3;  // workspace_max_m x = 1.2
  CHECK(ep.sendTrajectory(&bad, 1) == 0);
  CHECK(ep.lastRefusal().find("X in [200.0, 1200.0] mm") != std::string::npos);
}

TEST_CASE("A trajectory handed over while the robot repeats a packet is still taken at the next fresh one") {
  // The repeated packet (a keep-alive in lockstep, a duplicate on the wire) answers again and
  // decides nothing; the trajectory stays on offer instead of being dropped unseen (which left
  // the motion "not taken" until the motion timeout).
  RsiEndpoint ep(testConfig(), steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  peer.send(RsiPeer::rob(100, 500));
  peer.recv(100);
  peer.send(RsiPeer::rob(104, 500));
  peer.recv(100);
  const Pose target = poseFromKuka({505, 0, 700, 0, 0, 180});
  const uint64_t id = ep.sendTrajectory(&target, 1);
  REQUIRE(id != 0);
  for (int k = 0; k < 3; ++k) {  // the same packet again, three times
    peer.send(RsiPeer::rob(104, 500));
    CHECK(between(peer.recv(100), "<IPOC>", "</IPOC>") == "104");
  }
  waitFor([&] { return ep.health().duplicates == 3; });
  CHECK(ep.state().trajectory_id != id);  // not decided yet
  double x = 0;
  for (unsigned long long i = 0; i < 200 && !ep.state().trajectory_done; ++i) {
    peer.send(RsiPeer::rob(108 + 4 * i, 500 + x));
    x = std::stod(between(peer.recv(100), "X=\"", "\""));
  }
  CHECK(ep.state().trajectory_id == id);
  CHECK_FALSE(ep.state().trajectory_failed);
  CHECK(ep.state().trajectory_done);
  CHECK(x == Approx(5.0).margin(1e-6));
}

TEST_CASE("Link loss mid-motion: hold / then a returning robot starts a new session - clean stop sends Stop=1") {
  RsiEndpoint ep(testConfig(), steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  peer.send(RsiPeer::rob(1, 500));
  peer.recv(100);
  const uint64_t session = ep.state().session;
  CHECK(session == 1);
  const Pose target = poseFromKuka({800, 0, 700, 0, 0, 180});
  REQUIRE(ep.sendTrajectory(&target, 1) != 0);
  for (unsigned long long i = 2; i < 30; ++i) {
    peer.send(RsiPeer::rob(i, 500));
    peer.recv(100);
  }
  CHECK(ep.state().trajectory_active);
  // Silence longer than link_timeout_ms.
  waitFor([&] { return !ep.state().link_up; }, 1000);
  CHECK_FALSE(ep.state().link_up);
  CHECK_FALSE(ep.state().trajectory_active);
  CHECK(ep.health().link_losses == 1);
  CHECK(ep.sendTrajectory(&target, 1) == 0);  // refused while the link is down
  // The robot comes back (RSI restarted elsewhere): the start pose is latched again, correction 0.
  peer.send(RsiPeer::rob(500, 650));
  const std::string a = peer.recv(100);
  CHECK(a.find("<RKorr X=\"0.000000\" Y=\"0.000000\" Z=\"0.000000\"") != std::string::npos);
  CHECK(ep.state().start[0] == Approx(650));
  CHECK(ep.state().session == session + 1);  // what tells a watcher that missed the silence
  ep.requestStop();
  peer.send(RsiPeer::rob(504, 650));
  const std::string s = peer.recv(100);
  CHECK(s.find("<Stop>1</Stop>") != std::string::npos);
  CHECK(ep.sendTrajectory(&target, 1) == 0);  // stopping: no new motion
}

TEST_CASE("Trajectories keep velocity / acceleration and jerk within the limits") {
  MotionLimits l;
  Trajectory t;
  const Pose a = poseFromXyzAbc({0.5, 0, 0.7}, {0, 0, 180});
  const Pose b[2] = {poseFromXyzAbc({0.8, 0.2, 0.5}, {30, 0, 170}), poseFromXyzAbc({0.6, -0.1, 0.6}, {0, 10, 180})};
  REQUIRE(t.build(a, b, 2, l, 7));
  CHECK(t.id() == 7);
  const double dt = 0.001;
  double vmax = 0, amax = 0;
  Eigen::Vector3d p0 = t.sample(0).translation(), p1 = t.sample(dt).translation();
  Eigen::Vector3d v0 = (p1 - p0) / dt;
  for (double s = 2 * dt; s < t.duration(); s += dt) {
    const Eigen::Vector3d p2 = t.sample(s).translation();
    const Eigen::Vector3d v1 = (p2 - p1) / dt;
    vmax = std::max(vmax, v1.norm());
    amax = std::max(amax, ((v1 - v0) / dt).norm());
    p1 = p2;
    v0 = v1;
  }
  CHECK(vmax <= l.max_velocity_mps * 1.01);
  CHECK(amax <= l.max_acceleration_mps2 * 1.05);
  CHECK((t.endPose().translation() - b[1].translation()).norm() < 1e-12);
  CHECK((t.sample(0).translation() - a.translation()).norm() < 1e-12);
  Trajectory bad;
  CHECK_FALSE(bad.build(a, b, 0, l, 1));
}

TEST_CASE("Simulated robot at 12 ms and 4 ms: every packet answered") {
  for (double cycle : {12.0, 4.0}) {
    RsiConfig c = testConfig();
    c.cycle_ms = cycle;
    c.rt_priority = 80;  // as in production (SCHED_FIFO where permitted); the suite runs in parallel
    RsiEndpoint ep(c, steadyClock());
    ep.start();
    SimRobotConfig rc;
    rc.target_port = ep.port();
    rc.cycle_ms = cycle;
    SimRobotController robot(rc, c, nullptr);
    robot.start(150);
    robot.join();
    const auto st = robot.stats();
    CHECK(st.cycles == 150);
    // Each packet is answered in time or counted late by the robot; how many are late (or
    // superseded at the endpoint) is the scheduler's on a shared machine: rsi-bench measures it.
    CHECK(st.answers + st.late == 150);
    CHECK(st.answers >= 1);
    waitFor([&] { return ep.health().answered + ep.health().stale_skipped == 150; });
    // Every packet was answered, or superseded by a newer one that was (newest wins).
    CHECK(ep.health().answered + ep.health().stale_skipped == 150);
  }
}

TEST_CASE("Simulated robot stops with RSITimeout when answers stop") {
  SimRobotConfig rc;
  rc.target_port = 9;  // nothing listens (discard port on loopback): no answers
  rc.timeout_packets = 20;
  rc.cycle_ms = 4;
  RsiConfig c = testConfig();
  SimRobotController robot(rc, c, nullptr);
  robot.start(1000);
  robot.join();
  CHECK(robot.stopReason() == SimRobotStop::RsiTimeout);
  CHECK(robot.stats().late == 20);
}

TEST_CASE("Lockstep: virtual time advances one cycle per answered packet only while the cell waits") {
  LockstepPair cell;
  ManualClock& clock = cell.clock;
  RsiEndpoint& ep = cell.ep;
  SimRobotController& robot = cell.robot;
  // Nobody waits: no simulated time passes; keep-alive packets (one per link_timeout / 10 of
  // real time) keep the link up through three link timeouts.
  const uint64_t before = ep.health().answered;
  std::this_thread::sleep_for(std::chrono::milliseconds(180));
  CHECK(clock.nowNs() == 0);
  CHECK(ep.state().link_up);
  CHECK(ep.health().link_losses == 0);
  CHECK(ep.health().answered - before >= 10);
  CHECK(ep.health().answered - before <= 40);
  const Pose target = poseFromKuka({700, 50, 850, 0, 0, 180});
  const uint64_t id = ep.sendTrajectory(&target, 1);
  REQUIRE(id != 0);
  while (!(ep.state().trajectory_id == id && ep.state().trajectory_done)) clock.sleepUntilNs(clock.nowNs() + 4'000'000);
  clock.sleepUntilNs(clock.nowNs() + 200'000'000);  // let the arm settle
  const Pose p = robot.flangeNow();
  CHECK((p.translation() - target.translation()).norm() < 1e-4);
  CHECK(clock.nowNs() % 4'000'000 == 0);
  CHECK(clock.nowNs() > 200'000'000);
  robot.shutdown();
  robot.join();
  CHECK(robot.stats().late == 0);
}

TEST_CASE("Lockstep: the same waits give the same run however long the cell computes between them") {
  // What the cell sees after each wait (virtual time, commanded and actual pose) must not depend
  // on how much real time it spent computing: two runs with different computing times agree.
  auto run = [](int max_compute_us) {
    LockstepPair cell;
    ManualClock& clock = cell.clock;
    RsiEndpoint& ep = cell.ep;
    SimRobotController& robot = cell.robot;
    std::vector<std::array<double, 13>> seen;
    Rng rng(static_cast<uint64_t>(max_compute_us) + 7);
    const Pose targets[2] = {poseFromKuka({700, 50, 850, 0, 0, 180}), poseFromKuka({640, -30, 820, 0, 0, 180})};
    for (const Pose& target : targets) {
      const uint64_t id = ep.sendTrajectory(&target, 1);
      REQUIRE(id != 0);
      for (int k = 0; k < 400 && !(ep.state().trajectory_id == id && ep.state().trajectory_done); ++k) {
        clock.sleepUntilNs(clock.nowNs() + 1'000'000);
        const auto s = ep.state();
        std::array<double, 13> row{static_cast<double>(clock.nowNs())};
        for (std::size_t i = 0; i < 6; ++i) row[1 + i] = s.commanded[i];
        for (std::size_t i = 0; i < 6; ++i) row[7 + i] = s.actual[i];
        seen.push_back(row);
        // Computing: real time passes, simulated time must not.
        std::this_thread::sleep_for(std::chrono::microseconds(static_cast<int>(rng.uniform(0, max_compute_us))));
      }
    }
    robot.shutdown();
    robot.join();
    return seen;
  };
  const auto quick = run(0);
  const auto slow = run(3000);
  REQUIRE(quick.size() > 20);
  REQUIRE(quick.size() == slow.size());
  for (std::size_t k = 0; k < quick.size(); ++k) CHECK(quick[k] == slow[k]);
}

namespace {
// Freezes one thread of this process (cgroup v1 freezer, root only): a stand-in for a core that
// the hypervisor or an SMI takes away from the thread that runs on it. ok() is false where the
// freezer is not available; the destructor thaws the thread and removes the group.
class ThreadFreezer {
 public:
  explicit ThreadFreezer(const std::string& comm) {
    const std::string task_dir = "/proc/self/task";
    for (const auto& e : std::filesystem::directory_iterator(task_dir)) {
      std::ifstream f(e.path() / "comm");
      std::string name;
      std::getline(f, name);
      if (name == comm) tid_ = e.path().filename().string();
    }
    dir_ = "/sys/fs/cgroup/freezer/bincell-test-" + std::to_string(::getpid());
    if (tid_.empty() || !std::filesystem::exists("/sys/fs/cgroup/freezer/tasks")) return;
    std::error_code ec;
    std::filesystem::create_directory(dir_, ec);
    made_ = !ec;
    ok_ = made_ && write(dir_ + "/tasks", tid_);
  }
  ~ThreadFreezer() {
    if (!made_) return;
    write(dir_ + "/freezer.state", "THAWED");
    write("/sys/fs/cgroup/freezer/tasks", tid_);
    std::error_code ec;
    std::filesystem::remove(dir_, ec);
  }
  ThreadFreezer(const ThreadFreezer&) = delete;
  ThreadFreezer& operator=(const ThreadFreezer&) = delete;
  bool ok() const { return ok_; }
  bool freeze() {
    if (!write(dir_ + "/freezer.state", "FROZEN")) return false;
    for (int i = 0; i < 200; ++i) {
      std::ifstream f(dir_ + "/freezer.state");
      std::string st;
      f >> st;
      if (st == "FROZEN") return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return false;
  }
  bool thaw() { return write(dir_ + "/freezer.state", "THAWED"); }

 private:
  static bool write(const std::string& path, const std::string& v) {
    std::ofstream f(path);
    f << v << std::flush;
    return static_cast<bool>(f);
  }
  std::string tid_, dir_;
  bool made_ = false, ok_ = false;
};

// The answer to `ipoc` (older answers skipped), or "" when none comes within ms.
std::string answerTo(const RsiPeer& peer, unsigned long long ipoc, int ms) {
  char buf[2048];
  const std::string want = "<IPOC>" + std::to_string(ipoc) + "</IPOC>";
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < until) {
    if (peer.recv(buf, sizeof buf, ms) == 0) return "";
    if (std::strstr(buf, want.c_str())) return buf;
  }
  return "";
}
bool answeredWithin(const RsiPeer& peer, unsigned long long ipoc, int ms) { return !answerTo(peer, ipoc, ms).empty(); }
}  // namespace

TEST_CASE("A standby RSI thread answers while the RSI thread cannot run, and without it the answers stop") {
  const bool with_standby = GENERATE(true, false);
  CAPTURE(with_standby);
  RsiConfig c = testConfig();
  c.standby_cpu = with_standby ? 0 : -1;
  c.link_timeout_ms = 5000;  // the 100 ms without answers below is not a lost link
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  unsigned long long ipoc = 100;
  for (int i = 0; i < 20; ++i) {  // link up, start pose latched
    peer.send(RsiPeer::rob(ipoc += 4));
    REQUIRE(answeredWithin(peer, ipoc, 500));
  }
  ThreadFreezer freezer("rsi");
  if (!freezer.ok()) {
    WARN("the cgroup freezer is not available here (needs root and /sys/fs/cgroup/freezer)");
    return;
  }
  const uint64_t standby_before = ep.health().standby_answered;
  REQUIRE(freezer.freeze());
  int answered = 0;
  constexpr int kPackets = 25;  // one every 4 ms while the RSI thread is frozen
  // Each answer is waited for as long as a loaded machine may take to run the standby (the
  // rule checked is that it answers every packet, not how soon); its absence needs no wait.
  const int wait_ms = with_standby ? 10000 : 20;
  for (int i = 0; i < kPackets; ++i) {
    const auto sent = std::chrono::steady_clock::now();
    peer.send(RsiPeer::rob(ipoc += 4));
    answered += answeredWithin(peer, ipoc, wait_ms) ? 1 : 0;
    std::this_thread::sleep_until(sent + std::chrono::milliseconds(4));
  }
  REQUIRE(freezer.thaw());
  if (with_standby) {
    CHECK(answered == kPackets);
    CHECK(ep.health().standby_answered - standby_before == static_cast<uint64_t>(kPackets));
  } else {
    CHECK(answered == 0);
  }
  // Thawed, the RSI thread answers again (the standby may race it for each packet).
  for (int i = 0; i < 10; ++i) {
    peer.send(RsiPeer::rob(ipoc += 4));
    CHECK(answeredWithin(peer, ipoc, 500));
  }
  CHECK(ep.health().parse_errors == 0);
  CHECK(ep.health().answered == ep.health().packets - ep.health().stale_skipped);
}


TEST_CASE("A cycle held up mid-way is covered by the other thread: the robot holds for it and the step clamp still holds") {
  const bool with_standby = GENERATE(true, false);
  CAPTURE(with_standby);
  RsiConfig c = testConfig();
  c.standby_cpu = with_standby ? 0 : -1;
  c.cover_after_us = 1000;
  c.limits.max_step_mm = 0.5;
  c.link_timeout_ms = 5000;  // the stall below is not a lost link
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  unsigned long long ipoc = 1000;
  for (int i = 0; i < 10; ++i) {  // link up, start pose latched
    peer.send(RsiPeer::rob(ipoc += 4, 500));
    REQUIRE(!answerTo(peer, ipoc, 500).empty());
  }
  const Pose target = poseFromKuka({520, 0, 700, 0, 0, 180});
  REQUIRE(ep.sendTrajectory(&target, 1) != 0);
  // The robot keeps its clock: a packet every 4 ms whatever comes back; answers are collected
  // by IPOC as they arrive.
  std::map<unsigned long long, double> x_of;  // IPOC -> the correction X of its answer
  int twice = 0;
  char buf[2048];
  auto collect = [&](std::chrono::steady_clock::time_point until) {
    for (auto now = std::chrono::steady_clock::now(); now < until; now = std::chrono::steady_clock::now()) {
      const int ms = std::max(1, static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(until - now).count()));
      if (peer.recv(buf, sizeof buf, ms) == 0) continue;
      const std::string a(buf);
      const unsigned long long ip = std::stoull(between(a, "<IPOC>", "</IPOC>"));
      twice += x_of.count(ip) ? 1 : 0;
      x_of[ip] = std::stod(between(a, "X=\"", "\""));
    }
  };
  constexpr int kPackets = 160, kStallAt = 20, kStallUs = 15000;
  std::vector<unsigned long long> sent;
  auto next = std::chrono::steady_clock::now();
  for (int i = 0; i < kPackets; ++i) {
    if (i == kStallAt) ep.injectStall(1, kStallUs);  // this cycle's thread stops for 15 ms mid-way
    peer.send(RsiPeer::rob(ipoc += 4, 500));
    sent.push_back(ipoc);
    collect(next += std::chrono::milliseconds(4));
  }
  // The robot goes on until the trajectory is done (on a busy machine fewer cycles may have been
  // answered by now), bounded.
  for (int i = 0; i < 2000 && !ep.state().trajectory_done; ++i) {
    peer.send(RsiPeer::rob(ipoc += 4, 500));
    sent.push_back(ipoc);
    collect(next += std::chrono::milliseconds(4));
  }
  collect(std::chrono::steady_clock::now() + std::chrono::milliseconds(100));
  const EndpointHealth h = ep.health();
  CHECK(twice == 0);  // never two answers to one packet
  // The stalled cycle and the three packets that came while its thread was away.
  int stall_answered = 0;
  for (int i = kStallAt; i < kStallAt + 4; ++i) stall_answered += x_of.count(sent[static_cast<std::size_t>(i)]) ? 1 : 0;
  if (!with_standby) {
    // One thread: they wait for it, and only the newest of them is answered.
    CHECK(h.covered == 0);
    CHECK(stall_answered <= 2);
    return;
  }
  // The other thread answers them, holding the last correction sent. How many it covered
  // depends on when the scheduler ran it (rsi-bench --stall-every counts that); what holds
  // whatever it did: at least the newest got an answer, and every answer in the stall is the
  // last correction or one clamped step from it.
  CHECK(stall_answered >= 1);
  // The last correction answered before the stall (a packet may have been superseded).
  double before = -1;
  for (int i = kStallAt - 1; i >= 0 && before < 0; --i)
    if (x_of.count(sent[static_cast<std::size_t>(i)])) before = x_of[sent[static_cast<std::size_t>(i)]];
  CAPTURE(before, h.covered, h.standby_answered, h.stale_skipped);
  CHECK(before > 0);
  for (int i = kStallAt; i < kStallAt + 4; ++i) {
    const auto it = x_of.find(sent[static_cast<std::size_t>(i)]);
    if (it != x_of.end()) CHECK(std::abs(it->second - before) <= 0.5 + 1e-9);
  }
  // Also across the cover the step limit holds: the thread that came back took its step back.
  double max_step = 0, prev = std::nan("");
  for (const unsigned long long ip : sent) {
    if (!x_of.count(ip)) continue;
    if (!std::isnan(prev)) max_step = std::max(max_step, std::abs(x_of[ip] - prev));
    prev = x_of[ip];
  }
  CHECK(max_step <= 0.5 + 1e-9);
  CHECK(prev == Approx(20.0).margin(1e-6));
  CHECK(ep.state().trajectory_done);
  CHECK(h.parse_errors == 0);
}

TEST_CASE("A cover never repeats an answer across RSI sessions: a held-up first cycle of a returning robot is not covered") {
  RsiConfig c = testConfig();
  c.standby_cpu = 0;
  c.cover_after_us = 1000;
  c.link_timeout_ms = 60;
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  unsigned long long ipoc = 5000;
  for (int i = 0; i < 10; ++i) {
    peer.send(RsiPeer::rob(ipoc += 4, 500));
    REQUIRE(!answerTo(peer, ipoc, 500).empty());
  }
  const Pose target = poseFromKuka({505, 0, 700, 0, 0, 180});
  REQUIRE(ep.sendTrajectory(&target, 1) != 0);
  std::string last;
  for (int i = 0; i < 400 && !ep.state().trajectory_done; ++i) {
    peer.send(RsiPeer::rob(ipoc += 4, 500));
    last = answerTo(peer, ipoc, 500);
    std::this_thread::sleep_for(std::chrono::milliseconds(4));
  }
  REQUIRE(std::stod(between(last, "X=\"", "\"")) == Approx(5.0).margin(1e-6));  // the answer a cover would repeat
  const uint64_t session = ep.state().session;
  // Silent: the link is lost (waited for, however long the RSI thread takes to notice).
  for (int i = 0; i < 1000 && ep.state().link_up; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE_FALSE(ep.state().link_up);
  ep.injectStall(1, 15000);  // the returning robot's first cycle stops mid-way
  // The robot keeps its clock (a packet every 4 ms), then every answer that came is read.
  for (int i = 0; i < 8; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    peer.send(RsiPeer::rob(ipoc += 4, 505));
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(4));
  }
  int with_old_correction = 0, answered = 0;
  char buf[2048];
  for (int n = 0; n < 8 && peer.recv(buf, sizeof buf, 2000) > 0; ++n) {
    const std::string a(buf);
    ++answered;
    if (std::abs(std::stod(between(a, "X=\"", "\""))) > 1e-9) ++with_old_correction;
  }
  CHECK(ep.state().session == session + 1);
  CHECK(with_old_correction == 0);  // the new session starts from its own pose: zero correction
  CHECK(answered >= 1);  // once the thread is back: the check above is not empty
}

TEST_CASE("The busy-poll wait: a window that passed empty moves a whole period on instead of sleeping the poll timeout") {
  // A socket of our own, bound on loopback; the "robot" is a plain socket sending to it.
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in self{};
  self.sin_family = AF_INET;
  inet_pton(AF_INET, "127.0.0.1", &self.sin_addr);
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&self), sizeof self) == 0);
  socklen_t sl = sizeof self;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&self), &sl);
  RsiPeer robot(ntohs(self.sin_port));
  const int64_t period = 20'000'000, window = 4'000'000;
  const int poll_ms = 60000;  // the old wait slept this long once the window had passed
  const Clock& clock = steadyClock();
  SECTION("no packet: the wait moves on to the next period's window, not poll_ms") {
    // Where it waits is a pure function of the times (checked here on numbers, not on a clock):
    // the packet due one period after the last, or whole periods later once its window closed.
    const int64_t last = 1'000'000'000;
    CHECK(nextPacketDue(last + 1, last, period, window) == last + period);
    CHECK(nextPacketDue(last + period + window - 1, last, period, window) == last + period);  // still in the window
    CHECK(nextPacketDue(last + period + window, last, period, window) == last + 2 * period);  // closed: the next
    CHECK(nextPacketDue(last + 7 * period + window + 5, last, period, window) == last + 8 * period);
    // The wait itself: a window that passed empty is polled through and it returns; it never
    // comes back before the next window has opened (the lower bound is the code's, not the
    // scheduler's), and it does return (the 60 s poll_ms would be the old wait's sleep).
    const int64_t last_rx = clock.nowNs() - period - 3 * window;  // this period's window is over
    const int64_t t0 = clock.nowNs();
    CHECK(waitForPacket(fd, last_rx, period, window, poll_ms) == PacketWait::Timeout);
    CHECK(clock.nowNs() - t0 >= period - 4 * window);
  }
  SECTION("a packet already waiting when the window opens is seen in the window, while polling") {
    // A window of +-10 s around now and the packet queued before the call: whatever the
    // scheduler does, the wait starts inside the window and finds the packet by polling.
    const int64_t big_period = 40'000'000'000LL, big_window = 10'000'000'000LL;
    robot.send(RsiPeer::rob(4));
    pollfd pfd{fd, POLLIN, 0};
    REQUIRE(::poll(&pfd, 1, 5000) == 1);  // queued on loopback
    const int64_t last_rx = clock.nowNs() - big_period;  // due now
    CHECK(waitForPacket(fd, last_rx, big_period, big_window, poll_ms) == PacketWait::ReadableInWindow);
  }
  SECTION("before the window opens, a packet wakes the sleep and is seen as readable") {
    const int64_t big_period = 40'000'000'000LL, small_window = 1'000'000;
    robot.send(RsiPeer::rob(4));
    pollfd pfd{fd, POLLIN, 0};
    REQUIRE(::poll(&pfd, 1, 5000) == 1);
    const int64_t last_rx = clock.nowNs();  // next due 40 s on: the wait sleeps in ppoll
    CHECK(waitForPacket(fd, last_rx, big_period, small_window, poll_ms) == PacketWait::Readable);
  }
  ::close(fd);
}

TEST_CASE("The wait's schedule: a late packet does not move the next window - three late in a row or an early one do") {
  const int64_t P = 4'000'000, W = 200'000, us = 1000;
  int late = 0;
  int64_t a = nextScheduleAnchor(0, 1'000'000'000, false, P, W, late);  // the first packet anchors
  CHECK(a == 1'000'000'000);
  a = nextScheduleAnchor(a, a + P + 3 * us, true, P, W, late);  // seen while polling: its own time
  CHECK(a == 1'000'000'000 + P + 3 * us);
  const int64_t slot = a + P;
  CHECK(nextScheduleAnchor(a, slot + 40 * us, false, P, W, late) == slot);  // a wake-up's delay is not the robot's
  CHECK(late == 0);
  CHECK(nextScheduleAnchor(a, slot + 300 * us, false, P, W, late) == slot);  // late past the window: keep
  CHECK(late == 1);
  CHECK(nextScheduleAnchor(a, slot - 50 * us, false, P, W, late) == slot - 50 * us);  // early: the schedule moved
  CHECK(late == 0);
  CHECK(nextScheduleAnchor(a, a + 2 * P + 30 * us, false, P, W, late) == a + 2 * P);  // one packet skipped
  // The robot's phase moved 500 us later: two packets keep the old schedule, the third re-anchors.
  int64_t b = a;
  for (int i = 1; i <= 3; ++i) {
    const int64_t rx = a + i * P + 500 * us;
    b = nextScheduleAnchor(b, rx, false, P, W, late);
    CHECK(b == (i < 3 ? a + i * P : rx));
  }
  CHECK(late == 0);
  // Without a window there is no schedule to keep: every arrival is the anchor.
  CHECK(nextScheduleAnchor(a, slot + 300 * us, false, P, 0, late) == slot + 300 * us);
}

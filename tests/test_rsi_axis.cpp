// Axis-correction mode: the endpoint streams AK joint corrections from Cartesian plans and
// the simulated controller integrates them in joint space, over real loopback UDP.
#include <catch2/catch.hpp>
#include <chrono>
#include <thread>

#include "kuka_rsi/rsi_endpoint.h"
#include "kuka_rsi/sim_robot.h"
#include "rsi_peer.h"

using namespace cell;
using namespace cell::rsi;
using cell::test::between;
using cell::test::RsiPeer;

namespace {

// A ROS-style robot-side config: axis corrections in <AK>, Type "ImFree", no <Stop> element.
RsiConfig rosStyleAxis() {
  RsiConfig c;
  c.listen_port = 0;
  c.lock_memory = false;
  c.rt_priority = 0;
  c.link_timeout_ms = 200;
  c.mode = RsiMode::Axis;
  c.sentype = "ImFree";
  c.send_stop = false;
  c.limits.max_axis_step_deg = 0.5;
  return c;
}

void waitFor(const std::function<bool()>& cond, int ms = 3000) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!cond() && std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(ms))
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

double rotDeg(const Pose& a, const Pose& b) { return rad2deg(Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle()); }

// Drive a lockstep cell until the trajectory is done and the arm has settled.
void runTo(ManualClock& clock, RsiEndpoint& ep, uint64_t id) {
  for (int i = 0; i < 20000 && !(ep.state().trajectory_id == id && (ep.state().trajectory_done || ep.state().trajectory_failed)); ++i)
    clock.sleepUntilNs(clock.nowNs() + 4'000'000);
  clock.sleepUntilNs(clock.nowNs() + 400'000'000);
}

}  // namespace

TEST_CASE("Axis mode: the default tag is AK and a Cartesian plan is executed in joint space") {
  ManualClock clock(0);
  const RsiConfig c = rosStyleAxis();
  REQUIRE(c.correctionTag() == "AK");
  RsiEndpoint ep(c, clock);
  ep.start();
  SimRobotConfig rc;
  rc.target_port = ep.port();
  rc.home_xyzabc = {650, 0, 900, 0, 0, 180};
  SimRobotController robot(rc, c, &clock);
  robot.start();
  waitFor([&] { return ep.state().have_start; });
  REQUIRE(ep.state().have_start);
  const auto s0 = ep.state();
  CHECK(s0.axis_mode);
  // The start latched from ASPos and the Cartesian start is its forward kinematics.
  const Joints home = robot.jointsNow();
  for (std::size_t i = 0; i < 6; ++i) CHECK(s0.joints_start[i] == Approx(home[i]).margin(1e-3));
  CHECK(s0.start[0] == Approx(650).margin(0.01));
  CHECK(s0.start[2] == Approx(900).margin(0.01));

  // A move with translation and a 20 deg tilt, then a second one back through a waypoint.
  const Pose target = poseFromKuka({780, -120, 640, 15, 10, 170});
  uint64_t id = ep.sendTrajectory(&target, 1);
  REQUIRE(id != 0);
  runTo(clock, ep, id);
  Pose p = robot.flangeNow();
  CHECK((p.translation() - target.translation()).norm() < 1e-4);
  CHECK(rotDeg(p, target) < 0.01);
  // Reported axis positions, RIst and the endpoint's view agree with each other.
  const Joints q = robot.jointsNow();
  CHECK((ep.kinematics().forward(q).translation() - p.translation()).norm() < 1e-6);
  const auto s1 = ep.state();
  for (std::size_t i = 0; i < 6; ++i) {
    CHECK(s1.joints_actual[i] == Approx(q[i]).margin(1e-3));
    CHECK(s1.joints_commanded[i] == Approx(q[i]).margin(1e-3));
  }
  CHECK(s1.actual[0] == Approx(780).margin(0.01));
  CHECK(s1.actual[1] == Approx(-120).margin(0.01));
  CHECK(s1.commanded[2] == Approx(640).margin(0.01));
  const Pose back[2] = {poseFromKuka({600, 100, 800, 0, 0, 180}), poseFromKuka({650, 0, 900, 0, 0, 180})};
  id = ep.sendTrajectory(back, 2);
  REQUIRE(id != 0);
  runTo(clock, ep, id);
  p = robot.flangeNow();
  CHECK((p.translation() - back[1].translation()).norm() < 1e-4);
  const Joints end = robot.jointsNow();
  for (std::size_t i = 0; i < 6; ++i) CHECK(end[i] == Approx(home[i]).margin(1e-3));  // same branch, same joints
  robot.shutdown();
  robot.join();
  CHECK(robot.stopReason() == SimRobotStop::Shutdown);
  CHECK(robot.stats().late == 0);
  CHECK(ep.health().ik_failures == 0);
  CHECK(ep.health().missing_axis == 0);
}

TEST_CASE("Axis mode: AKorr tag, and a path planned below the per-axis step limit as the robot sees it") {
  RsiConfig c = rosStyleAxis();
  c.correction_tag = "AKorr";
  c.limits.max_axis_step_deg = 0.1;
  ManualClock clock(0);  // advanced one cycle per packet by this test
  RsiEndpoint ep(c, clock);
  ep.start();
  RsiPeer peer(ep.port());
  const std::string axes = "<AIPos A1=\"0\" A2=\"-90\" A3=\"90\" A4=\"0\" A5=\"45\" A6=\"0\"/>"
                           "<ASPos A1=\"0\" A2=\"-90\" A3=\"90\" A4=\"0\" A5=\"45\" A6=\"0\"/>";
  auto rob = [&](unsigned long long ipoc) { return "<Rob Type=\"KUKA\">" + axes + "<IPOC>" + std::to_string(ipoc) + "</IPOC></Rob>"; };
  peer.send(rob(1000));
  // Each answer is waited for as long as a loaded machine may take: the clock is the test's,
  // so no wait here is a deadline the endpoint must meet.
  std::string a = peer.recv(5000);
  REQUIRE(a.find("<AKorr A1=\"0.000000\"") != std::string::npos);
  waitFor([&] { return ep.state().have_start; });
  const Pose start = ep.kinematics().forward({0, -90, 90, 0, 45, 0});
  Pose target = start;
  target.translation() += Eigen::Vector3d(0.0, 0.15, -0.05);
  REQUIRE(ep.sendTrajectory(&target, 1) != 0);
  double max_step = 0;
  std::array<double, 6> prev{};
  for (unsigned long long i = 1; i < 200; ++i) {
    clock.advanceNs(4'000'000);
    peer.send(rob(1000 + 4 * i));
    a = peer.recv(5000);
    REQUIRE(between(a, "<IPOC>", "</IPOC>") == std::to_string(1000 + 4 * i));
    static const char* kKeys[6] = {"A1=\"", "A2=\"", "A3=\"", "A4=\"", "A5=\"", "A6=\""};
    for (std::size_t j = 0; j < 6; ++j) {
      const double v = std::stod(between(a, kKeys[j], "\""));
      max_step = std::max(max_step, std::abs(v - prev[j]));
      prev[j] = v;
    }
  }
  CHECK(max_step <= 0.1 + 1e-6);
  CHECK(max_step > 0.05);  // it did move, close to the limit
  // The joints' step limit slowed the whole path down when it was handed over: the clamp is a
  // guard and never shaped it.
  CHECK(ep.health().clamped_steps == 0);
}

TEST_CASE("Axis mode: a path through an unreachable pose is refused with the reason") {
  ManualClock clock(0);
  RsiConfig c = rosStyleAxis();
  c.workspace_max_m[0] = 2.5;  // the box lets it through: the arm's reach refuses it
  RsiEndpoint ep(c, clock);
  ep.start();
  SimRobotConfig rc;
  rc.target_port = ep.port();
  SimRobotController robot(rc, c, &clock);
  robot.start();
  waitFor([&] { return ep.state().have_start; });
  const Pose far = poseFromKuka({1900, 0, 600, 0, 0, 180});
  CHECK(ep.sendTrajectory(&far, 1) == 0);
  CHECK(ep.lastRefusal().find("out_of_reach") != std::string::npos);
  const Pose beyond_box = poseFromKuka({650, 0, 1500, 0, 0, 180});  // z above workspace_max_m 1.4
  CHECK(ep.sendTrajectory(&beyond_box, 1) == 0);
  CHECK(ep.lastRefusal().find("outside the workspace box") != std::string::npos);
  // Flange pointing straight along the forearm at home: A5 = 0, the wrist singularity.
  const Pose singular = ep.kinematics().forward({0, -90, 90, 0, 0, 0});
  CHECK(ep.sendTrajectory(&singular, 1) == 0);
  CHECK(ep.lastRefusal().find("wrist_singular") != std::string::npos);
  robot.shutdown();
  robot.join();
}

TEST_CASE("Axis mode: packets without axis data hold") {
  RsiConfig c = rosStyleAxis();
  RsiEndpoint ep(c, steadyClock());
  ep.start();
  RsiPeer peer(ep.port());
  for (unsigned long long i = 0; i < 5; ++i) {
    peer.send(RsiPeer::rob(500 + 4 * i));  // RIst only
    CHECK(peer.recv(200).find("<AK A1=\"0.000000\"") != std::string::npos);
  }
  waitFor([&] { return ep.health().answered == 5; });
  CHECK(ep.health().missing_axis == 5);
  CHECK_FALSE(ep.state().have_start);
}

TEST_CASE("Mode and correction tag that contradict each other are refused") {
  RsiConfig c;
  c.mode = RsiMode::Axis;
  c.correction_tag = "RKorr";
  CHECK_THROWS_WITH(RsiEndpoint(c, steadyClock()), Catch::Contains("rsi.mode axis needs AK or AKorr"));
  c.mode = RsiMode::Cartesian;
  c.correction_tag = "AK";
  CHECK_THROWS_WITH(RsiEndpoint(c, steadyClock()), Catch::Contains("rsi.mode cartesian needs RKorr"));
  c.correction_tag = "";
  CHECK(c.correctionTag() == "RKorr");
}

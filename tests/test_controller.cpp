// The controller's state machine in-process: the fake robot (tests/fake_robot.h) runs its
// cycles inside the controller's own waits, the mock sensors render the simulated bin; no UDP,
// no threads. The decisions (retries, complementary sweeps, stops, sensor and robot faults,
// journal errors) are checked here; tests/test_cell.cpp runs the same cell over real sockets.
#include <catch2/catch.hpp>
#include <sys/wait.h>
#include <unistd.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>

#include <chrono>
#include <filesystem>
#include <limits>
#include <optional>
#include <thread>
#include <fstream>
#include <nlohmann/json.hpp>

#include "controller/cell_controller.h"
#include "controller/config_loader.h"
#include "common/rng.h"
#include "controller/daemon.h"
#include "controller/held_motion.h"
#include "controller/picked_areas.h"
#include "controller/approachability.h"
#include "perception/disturbance.h"
#include "controller/reachability.h"
#include "controller/transit.h"
#include "controller/scan_plan.h"
#include "drivers/mock/mock_sensors.h"
#include "drivers/sim/sim_cell.h"
#include "fake_robot.h"

using namespace cell;
using cell::test::FakeRobot;

namespace {
std::string tempPath(const char* what) {
  static int n = 0;
  const std::string path = "/tmp/bincell_ctl_" + std::to_string(::getpid()) + "_" + std::to_string(++n) + "_" + what;
  std::filesystem::remove(path);  // left by an earlier process that had the same pid
  return path;
}

CellConfig testConfig(std::vector<std::string> sets = {}) {
  sets.push_back("controller.journal=" + tempPath("journal.jsonl"));
  return loadConfig(BINCELL_SOURCE_DIR "/tests/data/cell_test.yaml", sets);
}

// The simulated bin, the fake robot, the mock sensors and the controller, in one thread.
struct Cell {
  explicit Cell(const CellConfig& c)
      : cfg(c),
        sim(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim),
        robot(cfg.rsi, cfg.sim_robot.home_xyzabc),
        journal(cfg.controller.journal) {
    objects = sim.generate(cfg.sim.seed);
    auto flange = [this](int64_t t) { return robot.flangeAt(t); };
    scanner = std::make_unique<MockScanner>(sim, cfg.scanner, flange, robot, cfg.sim.seed ^ 0x5CA11ull);
    camera = std::make_unique<MockCamera>(sim, cfg.camera, flange, robot, cfg.sim.seed ^ 0xCA3Eull);
    const Pose T_E_T = cfg.frames.T_E_T.pose();
    const sim::GripperGeometry g{cfg.gripper.rod_radius_m, cfg.gripper.rod_length_m};
    robot.setVacuumFn([this, T_E_T, g](bool on, const Pose& T_B_E) {
      if (!on) return false;
      if (refuse_grasps > 0) {
        --refuse_grasps;
        return false;
      }
      return sim.grasp(T_B_E * T_E_T, g, rng).result == sim::GraspResult::Ok;
    });
    ctl = std::make_unique<CellController>(cfg, CellDevices{&robot, camera.get(), scanner.get(), &robot}, journal);
  }
  State run() { return ctl->run(stop); }
  /// The controller again, with observers.
  void observe(CellObserver obs) {
    ctl = std::make_unique<CellController>(cfg, CellDevices{&robot, camera.get(), scanner.get(), &robot}, journal, std::move(obs));
  }
  int remaining() {
    std::lock_guard lock(sim.mutex());
    return sim.world().presentCount();
  }
  std::vector<nlohmann::json> journalLines() const {
    std::vector<nlohmann::json> out;
    std::ifstream in(cfg.controller.journal);
    for (std::string line; std::getline(in, line);)
      if (!line.empty()) out.push_back(nlohmann::json::parse(line));
    return out;
  }

  CellConfig cfg;
  sim::SimCell sim;
  FakeRobot robot;
  Journal journal;
  std::unique_ptr<MockScanner> scanner;
  std::unique_ptr<MockCamera> camera;
  std::unique_ptr<CellController> ctl;
  std::atomic<bool> stop{false};
  Rng rng{7};
  int objects = 0;
  int refuse_grasps = 0;
};

// The scan sweep is the only motion sent with a speed cap.
bool sweeping(const FakeRobot& r, const Cell& c) {
  return r.state().motion == MotionStatus::Moving && c.ctl->state() == State::Scan && !r.speedCaps().empty() &&
         r.speedCaps().back() > 0;
}
}  // namespace

TEST_CASE("In-process: the state machine empties the bin, one journal line per pick") {
  Cell c(testConfig());
  REQUIRE(c.objects == 4);
  CHECK(c.run() == State::Done);
  CHECK(c.remaining() == 0);
  CHECK(c.ctl->stats().picked == 4);
  CHECK(c.ctl->stats().bin_empty_seen);
  const auto lines = c.journalLines();
  REQUIRE(lines.size() == 4);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    CHECK(lines[i]["success"] == true);
    CHECK(lines[i]["pick"] == i + 1);
    CHECK(lines[i]["attempts"] == 1);
  }
  CHECK(c.robot.counters().stops == 1);  // the clean stop at the end
  CHECK_FALSE(c.robot.state().link_up);
}

TEST_CASE("In-process: an empty bin is confirmed from the other side before Done, over what the first sweep did not see") {
  Cell c(testConfig({"sim.objects=0"}));
  CHECK(c.run() == State::Done);
  CHECK(c.ctl->stats().scans == 2);
  CHECK(c.ctl->stats().complementary_scans == 1);
  CHECK(c.ctl->stats().partial_scans == 1);  // the wall's blind strip only
  CHECK(c.ctl->stats().bin_empty_seen);
  CHECK(c.journalLines().empty());
}

TEST_CASE("In-process: an empty bin whose first scan saw the whole floor (walls too low to hide any of it) is Done without a second sweep") {
  Cell c(testConfig({"sim.objects=0", "bin.wall_height_m=0.01"}));
  CHECK(c.run() == State::Done);
  CHECK(c.ctl->stats().scans == 1);
  CHECK(c.ctl->stats().complementary_scans == 0);
  CHECK(c.ctl->stats().bin_empty_seen);
}

TEST_CASE("The rows of the floor a scan did not see: the span of the rows with cells left empty, none when all were seen (seeded)") {
  BinGeometry bin;
  bin.T_B_bin.xyz_m = {0.65, 0.02, 0.01};
  bin.T_B_bin.abc_deg = {3, 0, 0};
  bin.inner_size_m = {0.6, 0.4};
  const Pose T_B_bin = bin.T_B_bin.pose();
  Rng rng(77);
  for (int trial = 0; trial < 40; ++trial) {
    // A grid of points on the floor (bin frame, 2 mm apart) with a strip of rows left out, and
    // now and then a few points missing elsewhere (fewer than a row's 1 %).
    const bool strip = trial % 4 != 0;
    const double y0 = rng.uniform(-0.2, 0.1), y1 = y0 + rng.uniform(0.02, 0.1);
    perception::OrganizedCloud cloud;
    cloud.resize(200, 300);
    for (int r = 0; r < 200; ++r)
      for (int k = 0; k < 300; ++k) {
        const double x = -0.3 + (k + 0.5) * 0.002, y = -0.2 + (r + 0.5) * 0.002;
        if (strip && y > y0 && y < y1) continue;
        if (k == 150 && r % 7 == 0) continue;  // a lone dropout
        cloud.xyz[static_cast<std::size_t>(r) * 300 + static_cast<std::size_t>(k)] =
            (T_B_bin * Eigen::Vector3d(x, y, rng.uniform(0.0, 0.1))).cast<float>();
      }
    INFO("trial " << trial << ": strip " << strip << " " << y0 << " .. " << y1);
    const std::array<double, 2> u = unseenRows(cloud, bin);
    if (!strip) {
      CHECK_FALSE(u[0] <= u[1]);
      continue;
    }
    REQUIRE(u[0] <= u[1]);
    CHECK(u[0] <= y0 + 0.005);  // the rows holding the strip, to the row's size
    CHECK(u[1] >= std::min(0.2, y1) - 0.005);
    CHECK(u[0] >= y0 - 0.007);
    CHECK(u[1] <= y1 + 0.007);
  }
  // Nothing at all (or only points that are not numbers): every row unseen.
  perception::OrganizedCloud none;
  none.resize(10, 10);
  const std::array<double, 2> all = unseenRows(none, bin);
  CHECK(all[0] == Approx(-0.2));
  CHECK(all[1] == Approx(0.2));
}

TEST_CASE("A lying part's hidden ends: as seen where the floor shows its ends, as long as the part was where another lay over it, to the limit (seeded)") {
  Rng rng(909);
  const double max_extra = 0.15;
  BinGeometry bin;  // 1 m square around the parts: its walls are far
  bin.T_B_bin.xyz_m = {0.65, 0.0, 0.0};
  bin.inner_size_m = {1.0, 1.0};
  int covered_cases = 0;
  for (int trial = 0; trial < 60; ++trial) {
    CAPTURE(trial);
    // A cylinder on the floor along a random horizontal direction; the scan sees its upper
    // half and the floor around it (2 mm grid), with noise.
    const double R = rng.uniform(0.01, 0.035), len = rng.uniform(0.06, 0.24), phi = rng.uniform(0, 2 * M_PI);
    const Eigen::Vector3d a(std::cos(phi), std::sin(phi), 0), up(0, 0, 1), side = up.cross(a);
    const Eigen::Vector3d centre(0.65 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), R);
    // With trial % 3: 0 all seen, 1 the + end under a box lying over it, 2 the same with the
    // box's points gone (the box was picked since).
    const int kind = trial % 3;
    const double hidden = kind ? rng.uniform(0.02, 0.6 * len) : 0.0;  // of the + end, under the box
    const double box_top = 2 * R + rng.uniform(0.01, 0.05);
    auto underBox = [&](const Eigen::Vector3d& p) {
      const double t = (p - centre).dot(a);
      return kind && t > 0.5 * len - hidden - 0.01 && std::abs((p - centre).dot(side)) < R + 0.03;
    };
    std::vector<Eigen::Vector3f> pts;
    auto add = [&](const Eigen::Vector3d& p) {
      pts.push_back((p + Eigen::Vector3d(rng.normal(0, 2e-4), rng.normal(0, 2e-4), rng.normal(0, 2e-4))).cast<float>());
    };
    for (double x = -0.2; x <= 0.2; x += 0.002)
      for (double y = -0.2; y <= 0.2; y += 0.002) {
        const Eigen::Vector3d p = centre + x * a + y * side;
        if (std::abs(x) < 0.5 * len && std::abs(y) < R) continue;  // under the part
        const Eigen::Vector3d f(p.x(), p.y(), 0.0);
        if (underBox(f)) {
          if (kind == 1) add(Eigen::Vector3d(p.x(), p.y(), box_top));
          continue;
        }
        add(f);
      }
    for (double t = -0.5 * len; t <= 0.5 * len; t += 0.002)
      for (double ang = -1.3; ang <= 1.3; ang += 0.1) {
        const Eigen::Vector3d p = centre + t * a + R * (std::cos(ang) * up + std::sin(ang) * side);
        if (!underBox(p)) add(p);
      }
    // The detection: what was seen of it (its + end cut by the box).
    perception::Detection d;
    d.kind = perception::DetectionKind::Cylinder;
    d.radius_m = R;
    d.axis = a;
    d.approach_normal = up;
    const double seen0 = -0.5 * len, seen1 = 0.5 * len - (kind ? hidden + 0.01 : 0.0);
    d.length_m = seen1 - seen0;
    d.centroid = centre + 0.5 * (seen0 + seen1) * a + R * up;
    const perception::Detection h = withHiddenEnds(d, pts, bin, max_extra);
    // The part as the way out takes it: heldPart's capsule, along the axis.
    const HeldPart cap = heldPart(h, Pose::Identity(), bin, 0.0);
    const double t_a = (cap.a_T - centre).dot(a), t_b = (cap.b_T - centre).dot(a);
    const double lo = std::min(t_a, t_b), hi = std::max(t_a, t_b);
    const double margin = 0.1 * std::max(d.length_m, 2 * R);  // heldPart's own, at each end
    // Never shorter than seen with heldPart's margin, never longer than the limit allows.
    CHECK(lo <= seen0 - margin + 1e-9);
    CHECK(hi >= seen1 + margin - 1e-9);
    CHECK(hi - lo <= d.length_m + 2 * std::max(max_extra, margin) + 1e-9);
    // The end the floor shows stays (to a slab and the tolerance).
    CHECK(lo >= seen0 - std::max(margin, 0.011) - 1e-9);
    if (kind == 0) CHECK(hi <= seen1 + std::max(margin, 0.011) + 1e-9);
    // The end under the box: the part is taken as long as it is (to the limit).
    if (kind) {
      CHECK(hi >= std::min(0.5 * len, seen1 + max_extra) - 0.005);
      ++covered_cases;
    }
    CHECK(h.radius_m == d.radius_m);
    // A wall across the hidden end's way: it ends its radius and 5 mm inside the wall's face.
    if (kind) {
      BinGeometry tight = bin;
      const Eigen::Vector3d end = centre + (seen1 + 0.04) * a;  // a wall 4 cm past the seen end
      tight.T_B_bin.xyz_m = {end.x() - 0.5 * a.x(), end.y() - 0.5 * a.y(), 0.0};
      tight.T_B_bin.abc_deg = {rad2deg(phi), 0, 0};
      tight.inner_size_m = {1.0, 1.0};
      const HeldPart in = heldPart(withHiddenEnds(d, pts, tight, max_extra), Pose::Identity(), tight, 0.0);
      const double reach = std::max((in.a_T - centre).dot(a), (in.b_T - centre).dot(a));
      // (heldPart's own capsule, a diameter at least, may reach further: it is taken as seen)
      const double own = 0.5 * (seen0 + seen1) + 0.6 * std::max(d.length_m, 2 * R);
      CHECK(reach <= std::max(seen1 + 0.04 - R - 0.005, own) + 1e-6);
      CHECK(reach >= seen1 + 0.04 - R - 0.005 - 0.0051);
    }
  }
  CHECK(covered_cases == 40);
  // A top face, or a cylinder that is not a number, comes back as it was.
  perception::Detection top;
  top.kind = perception::DetectionKind::TopFace;
  top.radius_m = 0.02;
  top.centroid = {0.65, 0, 0.1};
  const perception::Detection t2 = withHiddenEnds(top, {}, bin, max_extra);
  CHECK(t2.length_m == top.length_m);
  CHECK(t2.centroid == top.centroid);
  perception::Detection bad;
  bad.kind = perception::DetectionKind::Cylinder;
  bad.radius_m = 0.02;
  bad.length_m = 0.1;
  bad.axis = {1, 0, 0};
  bad.centroid = {std::numeric_limits<double>::quiet_NaN(), 0, 0.04};
  const perception::Detection b2 = withHiddenEnds(bad, {Eigen::Vector3f(0.65f, 0.f, 0.f)}, bin, max_extra);
  CHECK(b2.length_m == bad.length_m);
}

TEST_CASE("A sweep starts from the end that makes the way to it and on to the next pose the shorter, with the line, the orientation and the time kept (seeded)") {
  BinGeometry bin;
  bin.T_B_bin.xyz_m = {0.65, 0.0, 0.0};
  bin.inner_size_m = {0.6, 0.4};
  const ScanSweep full = planSweep(bin, ScanConfig{});
  Rng rng(31);
  auto way = [](const ScanSweep& s, const Eigen::Vector3d& from, const Eigen::Vector3d& next) {
    return (from - s.start.translation()).norm() + (s.end.translation() - next).norm();
  };
  int turned = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d from(rng.uniform(0.2, 1.1), rng.uniform(-0.6, 0.6), rng.uniform(0.2, 1.2));
    const Eigen::Vector3d next(rng.uniform(0.2, 1.1), rng.uniform(-0.6, 0.6), rng.uniform(0.2, 1.2));
    const ScanSweep s = trial % 2 ? full : partialSweep(full, bin, rng.uniform(-0.2, 0.0), rng.uniform(0.0, 0.2));
    const ScanSweep o = nearerWay(s, from, next);
    ScanSweep back = s;
    std::swap(back.start, back.end);
    CHECK(way(o, from, next) <= std::min(way(s, from, next), way(back, from, next)) + 1e-12);
    const bool same = o.start.isApprox(s.start) && o.end.isApprox(s.end);
    CHECK((same || (o.start.isApprox(s.end) && o.end.isApprox(s.start))));
    CHECK(o.duration_s == s.duration_s);
    if (!same) ++turned;
  }
  CHECK(turned > 20);
  CHECK(turned < 180);
  // A position that is not a number keeps the sweep as planned.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const ScanSweep kept = nearerWay(full, Eigen::Vector3d(nan, 0, 0), Eigen::Vector3d(0.65, -0.3, 0.9));
  CHECK(kept.start.isApprox(full.start));
}

TEST_CASE("In-process: a pick that fails is retried on the correction grid and journaled with its attempts") {
  Cell c(testConfig({"sim.objects=1"}));
  c.refuse_grasps = 2;  // the first two presses find no vacuum
  CHECK(c.run() == State::Done);
  CHECK(c.ctl->stats().picked == 1);
  CHECK(c.ctl->stats().failed_picks == 2);
  CHECK(c.ctl->stats().picks_with_retry == 1);
  const auto lines = c.journalLines();
  REQUIRE(lines.size() == 1);
  CHECK(lines[0]["attempts"] == 3);
  // The correction that held is the grid's second point, not zero.
  const auto& o = lines[0]["success_offset_m"];
  CHECK(std::hypot(o[0].get<double>(), o[1].get<double>(), o[2].get<double>()) > 0);
}

TEST_CASE("In-process: a candidate whose every attempt fails is journaled as failed and the cell goes on") {
  Cell c(testConfig({"sim.objects=1", "controller.max_retries=1", "controller.max_scans_without_pick=1"}));
  c.refuse_grasps = 1000;
  CHECK(c.run() == State::Done);
  CHECK(c.ctl->stats().picked == 0);
  const auto lines = c.journalLines();
  REQUIRE_FALSE(lines.empty());
  CHECK(lines[0]["success"] == false);
  CHECK(lines[0]["attempts"] == 2);
  CHECK_FALSE(lines[0].contains("pick"));
}

TEST_CASE("In-process: neighbours moved by a pick are found in the image difference and skipped without a re-scan") {
  // Every pick moves the parts touching it. Over three seeded bins some are seen to move; none
  // is grasped where it was (every attempt holds).
  uint64_t detected = 0;
  for (const char* seed : {"11", "12", "13"}) {
    CAPTURE(seed);
    Cell c(testConfig({"sim.objects=10", "sim.nudge_probability=1.0", std::string("sim.seed=") + seed}));
    CHECK(c.run() == State::Done);
    CHECK(c.remaining() == 0);
    CHECK(c.ctl->stats().picked == 10);
    CHECK(c.ctl->stats().pick_attempts == 10);
    CHECK(c.ctl->stats().scans < c.ctl->stats().picked);  // several picks per scan
    detected += c.ctl->stats().disturbances_detected;
  }
  CHECK(detected > 0);
}

TEST_CASE("In-process: a stop during the sweep ends it at once - the arm held, no pick journaled") {
  Cell c(testConfig());
  int64_t stopped_at = -1;
  uint64_t motions_at_stop = 0;
  c.robot.onCycle([&](FakeRobot& r) {
    if (stopped_at < 0 && sweeping(r, c)) {
      c.stop.store(true);
      stopped_at = r.nowNs();
      motions_at_stop = r.counters().motions;
    }
  });
  CHECK(c.run() == State::Fault);
  REQUIRE(stopped_at > 0);
  CHECK(c.ctl->stats().fault == "stopped during the scan");
  CHECK(c.robot.counters().motions == motions_at_stop);  // nothing moved the arm after the stop
  CHECK(c.robot.counters().holds >= 1);
  CHECK(c.journalLines().empty());
  CHECK(c.ctl->stats().picked == 0);
}

TEST_CASE("In-process: the scanner dropping mid-sweep ends the sweep with its reason, the re-scan empties the bin") {
  Cell c(testConfig({"sim.scanner_faults.disconnect_after=150", "sim.scanner_faults.reconnect_after_ms=200"}));
  CHECK(c.run() == State::Done);
  CHECK(c.remaining() == 0);
  // The broken sweep, and at most one start while the scanner was still reconnecting.
  CHECK(c.ctl->stats().scan_failures >= 1);
  CHECK(c.ctl->stats().scan_failures <= 2);
  CHECK(c.ctl->stats().rescans >= 1);
  CHECK(c.scanner->counters().profiles > 0);
}

TEST_CASE("In-process: a scanner that never comes back faults with the reason, promptly") {
  Cell c(testConfig({"sim.scanner_faults.disconnect_after=150", "sim.scanner_faults.reconnect_after_ms=600000"}));
  CHECK(c.run() == State::Fault);
  CHECK_THAT(c.ctl->stats().fault, Catch::Contains("scanner"));
  // A handful of attempts, not a motion timeout's worth of spinning.
  CHECK(c.robot.nowNs() - 1'000'000'000 < 120'000'000'000);
}

TEST_CASE("In-process: an arm that stops following mid-motion is a stalled motion within the stall timeout") {
  Cell c(testConfig({"controller.stall_timeout_s=2.0"}));
  int64_t frozen_at = -1;
  c.robot.onCycle([&](FakeRobot& r) {
    if (frozen_at < 0 && c.ctl->state() == State::Pick && r.state().motion == MotionStatus::Moving) {
      r.freeze(true);
      frozen_at = r.nowNs();
    }
  });
  CHECK(c.run() == State::Fault);
  REQUIRE(frozen_at > 0);
  CHECK_THAT(c.ctl->stats().fault, Catch::Contains("motion stalled"));
  // Noticed after the stall timeout, not after the 60 s motion timeout.
  const double after_s = static_cast<double>(c.robot.nowNs() - frozen_at) * 1e-9;
  CHECK(after_s >= 2.0);
  CHECK(after_s < 10.0);
  CHECK(c.journalLines().empty());
}

TEST_CASE("In-process: a link lost mid-pick faults at once with the reason") {
  Cell c(testConfig());
  c.robot.onCycle([&](FakeRobot& r) {
    if (r.state().link_up && c.ctl->state() == State::Pick && r.state().motion == MotionStatus::Moving) r.dropLink();
  });
  CHECK(c.run() == State::Fault);
  CHECK(c.ctl->stats().fault == "robot link lost during motion");
  CHECK(c.ctl->stats().picked == 0);
}

TEST_CASE("In-process: the time book accounts for the whole run") {
  Cell c(testConfig({"sim.objects=3"}));
  const int64_t t0 = c.robot.nowNs();
  REQUIRE(c.run() == State::Done);
  const double run_s = static_cast<double>(c.robot.nowNs() - t0) * 1e-9;
  const TimeBook& t = c.ctl->stats().time;
  const double by_state = t.scans_s + t.perception_s + t.planning_s + t.camera_s + t.pick_place_s + t.other_s;
  // Every step's time is booked to its state; what is left is the stop at the end (holdAndStop).
  CHECK(by_state <= run_s + 1e-9);
  CHECK(by_state >= run_s - 3.0);
  CHECK(t.scans_s > 0);
  CHECK(t.pick_place_s > 0);
  // Within pick and place: the arm's motion, its settling, the vacuum and the retries.
  CHECK(t.motion_s > 0);
  CHECK(t.motion_s + t.settle_s + t.vacuum_s + t.retries_s <= t.pick_place_s + 1e-9);
  // The floor is positive (that no run beats it is checked with the simulated robot, which
  // keeps the limits: test_cell; this fake robot moves as fast as asked).
  CHECK(t.floor_s > 0);
  const auto j = cycleJson(t, run_s, c.ctl->stats().picked);
  CHECK(j["cycle_efficiency"].get<double>() == Approx(t.floor_s / run_s));
  CHECK(j["seconds_per_pick"]["motion"].get<double>() == Approx(t.motion_s / 3));
}

TEST_CASE("In-process: a link lost with the vacuum on journals a part on the gripper - the next start waits for the ack") {
  const CellConfig cfg = testConfig();
  {
    Cell c(cfg);
    c.robot.onCycle([&](FakeRobot& r) {
      if (r.state().link_up && r.counters().vacuum_on > 0 && r.state().motion == MotionStatus::Moving) r.dropLink();
    });
    CHECK(c.run() == State::Fault);
    CHECK(c.ctl->stats().part_on_gripper);
    CHECK(c.journal.partOnGripper());
    CHECK_THAT(faultAdvice(c.ctl->stats().fault, true), Catch::Contains("AUT") && Catch::Contains("ack-gripper"));
  }
  Cell again(cfg);  // the same journal: it remembers
  REQUIRE(again.journal.partOnGripper());
  std::atomic<bool> ack{false};
  uint64_t motions_while_waiting = 99;
  std::thread op([&] {
    // The operator: sees the cell waiting, clears the gripper, acknowledges.
    for (int i = 0; i < 2000 && again.ctl->state() != State::Paused; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    motions_while_waiting = again.robot.counters().motions;
    ack.store(true);
  });
  CellController::Controls controls;
  controls.ack_gripper = &ack;
  const State end = again.ctl->run(again.stop, controls);
  op.join();
  CHECK(motions_while_waiting == 0);
  CHECK(end == State::Done);
  CHECK_FALSE(again.journal.partOnGripper());
  CHECK_FALSE(readJournal(cfg.controller.journal).part_on_gripper);
}

TEST_CASE("In-process: a new bin said under a paused cell is taken even when the resume or the stop follows at once") {
  for (const int mode : {0, 1, 2}) {
    const bool then_stop = mode == 1;
    const bool disk_fails = mode == 2;  // the header's first writes fail: still paused until written
    DYNAMIC_SECTION((mode == 0 ? "new-bin, then resume" : mode == 1 ? "new-bin, then stop" : "new-bin while the disk fails, then resume")) {
      Cell c(testConfig({"sim.objects=2"}));
      const uint64_t segments_before = readJournal(c.cfg.controller.journal).segments;
      std::atomic<bool> pause{false}, new_bin{false};
      // The pause comes with the first motion (on the controller's own thread: whatever the
      // scheduler does, the cell is mid-run when it pauses, and then waits paused for as long
      // as the operator takes).
      bool fired = false;  // the controller's thread only: the pause is asked for once
      c.robot.onCycle([&](FakeRobot& r) {
        if (!fired && r.counters().motions > 0) {
          fired = true;
          pause.store(true);
        }
      });
      std::thread op([&] {
        // The operator: wait for Paused (bounded only so that a broken cell fails, not hangs),
        // then say new bin and resume (or stop) in one breath.
        const auto t0 = std::chrono::steady_clock::now();
        while (c.ctl->state() != State::Paused && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
          std::this_thread::sleep_for(std::chrono::milliseconds(2));
        if (disk_fails) c.journal.injectWriteFailures(3);
        new_bin.store(true);
        if (then_stop) c.stop.store(true);
        pause.store(false);
      });
      CellController::Controls controls;
      controls.pause = &pause;
      controls.new_bin = &new_bin;
      controls.new_bin_id = [] { return std::string("bin B"); };
      const State end = c.ctl->run(c.stop, controls);
      op.join();
      CHECK(end == (then_stop ? State::Fault : State::Done));
      CHECK_FALSE(new_bin.load());  // taken
      const JournalState j = readJournal(c.cfg.controller.journal);
      CHECK(j.segments == segments_before + 1);
      CHECK(j.bin == "bin B");
    }
  }
}

TEST_CASE("Transit: a held part's clearance from the walls, over generated parts and ways out of the bin") {
  const BinGeometry bin;  // inner 0.6 x 0.4, walls 0.25 high, 12 mm thick, centred at x 0.65
  GripperConfig g;
  Rng rng(2026);
  int crossings_found = 0;
  for (int i = 0; i < 300; ++i) {
    perception::Detection d;
    const bool top = rng.uniform(0, 1) < 0.5;
    d.kind = top ? perception::DetectionKind::TopFace : perception::DetectionKind::Cylinder;
    d.radius_m = rng.uniform(0.01, 0.05);
    d.length_m = rng.uniform(0.03, 0.25);
    const double h = top ? d.length_m : d.radius_m * 2;
    d.centroid = {0.65 + rng.uniform(-0.2, 0.2), rng.uniform(-0.12, 0.12), h};
    d.axis = top ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d(std::cos(i), std::sin(i), 0);
    d.approach_normal = Eigen::Vector3d::UnitZ();
    const Pose cup = poseFromXyzAbc(d.centroid, {0, 0, 180});
    const HeldPart held = heldPart(d, cup, bin, 0.003);
    // The part hangs from the cup: its lowest point is the object's bottom (a standing one
    // down to the floor), less the margin.
    CHECK(lowestPoint(cup, held) == Approx(top ? -d.radius_m - 0.003 : h - 2 * d.radius_m - 0.003).margin(1e-9));
    // Over the part's own spot the clearance is positive once its lowest point is over the rim.
    Pose up = cup;
    up.translation().z() += 0.25 + 0.01 - lowestPoint(cup, held);
    CHECK(wallClearance(up, bin, g, &held) > 0);
    // Straight across the +y wall at the cup's height: found, the first hit no earlier than
    // the part's edge reaches the wall's inner face.
    Pose out = cup;
    out.translation().y() = 0.45;
    std::string why;
    const int k = firstWallHit(cup, {out}, bin, g, &held, 0.005, &why);
    if (k >= 0) {
      ++crossings_found;
      CHECK_THAT(why, Catch::Contains("bin wall"));
    }
    // The same way at a height where the part clears the rim: nothing touches.
    Pose up_out = out;
    up_out.translation().z() = up.translation().z();
    CHECK(firstWallHit(up, {up_out}, bin, g, &held, 0.005) < 0);
  }
  CHECK(crossings_found == 300);  // every part at its pick height is below the rim
  // A part or a pose that is not a number is never "clear".
  perception::Detection bad;
  bad.radius_m = std::numeric_limits<double>::quiet_NaN();
  bad.length_m = 1e300;
  const HeldPart nan_part = heldPart(bad, Pose::Identity(), bin, 0.003);
  CHECK(wallClearance(poseFromXyzAbc({0.65, 0, 0.5}, {0, 0, 180}), bin, g, &nan_part) < 0);
  Pose nan_pose = Pose::Identity();
  nan_pose.translation().x() = std::numeric_limits<double>::quiet_NaN();
  CHECK(wallClearance(nan_pose, bin, g, nullptr) < 0);
}

TEST_CASE("A partial sweep covers the span it was asked for, on the full sweep's line, and the cell re-scans only what changed") {
  const CellConfig cfg = testConfig({"sim.objects=20", "sim.mix=mixed"});
  for (const bool comp : {false, true}) {
    const ScanSweep full = planSweep(cfg.bin, cfg.scan, comp);
    Rng rng(comp ? 5 : 6);
    for (int i = 0; i < 100; ++i) {
      const double y0 = rng.uniform(-0.3, 0.25), y1 = y0 + rng.uniform(0.0, 0.3);
      const ScanSweep p = partialSweep(full, cfg.bin, y0, y1);
      const Pose T_bin_B = cfg.bin.T_B_bin.pose().inverse();
      const Eigen::Vector3d s = T_bin_B * p.start.translation(), e = T_bin_B * p.end.translation();
      const double half = cfg.bin.inner_size_m[1] / 2 + cfg.scan.margin_m;
      CHECK(s.y() == Approx(std::clamp(y0, -half, half)).margin(1e-9));
      CHECK(e.y() == Approx(std::clamp(y1, -half, half)).margin(1e-9));
      // The same line (x, height) and orientation as the full sweep.
      CHECK(s.x() == Approx((T_bin_B * full.start.translation()).x()).margin(1e-9));
      CHECK(s.z() == Approx((T_bin_B * full.start.translation()).z()).margin(1e-9));
      CHECK(Eigen::AngleAxisd(p.start.linear().transpose() * full.start.linear()).angle() < 1e-9);
      CHECK(p.duration_s == Approx(full.duration_s * (e.y() - s.y()) / (2 * half)).margin(1e-9));
    }
  }
  // A whole run: some re-scans are partial, and the bin is still emptied and confirmed empty.
  Cell c(cfg);
  CHECK(c.run() == State::Done);
  CHECK(c.remaining() == 0);
  CHECK(c.ctl->stats().partial_scans >= 1);
  CHECK(c.ctl->stats().bin_empty_seen);
}

TEST_CASE("Wall crossing: over generated ways, found exactly where one end is inside the walls and the other outside, on the wall's middle") {
  BinGeometry bin;
  bin.T_B_bin = {{0.65, 0.05, 0.1}, {0, 0, 20}};  // turned and raised: the test works in the bin's frame
  const Pose T = bin.T_B_bin.pose();
  const double hx = 0.5 * (bin.inner_size_m[0] + bin.wall_thickness_m), hy = 0.5 * (bin.inner_size_m[1] + bin.wall_thickness_m);
  Rng rng(77);
  int found = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d a_bin(rng.uniform(-0.6, 0.6), rng.uniform(-0.45, 0.45), rng.uniform(0, 0.8));
    const Eigen::Vector3d b_bin(rng.uniform(-0.6, 0.6), rng.uniform(-0.45, 0.45), rng.uniform(0, 0.8));
    auto inside = [&](const Eigen::Vector3d& p) { return std::abs(p.x()) < hx && std::abs(p.y()) < hy; };
    Eigen::Vector3d at;
    const bool crosses = wallCrossing(T * a_bin, T * b_bin, bin, at);
    CHECK(crosses == (inside(a_bin) != inside(b_bin)));
    if (!crosses) continue;
    ++found;
    const Eigen::Vector3d q = T.inverse() * at;
    // On the wall's middle line (seen from above), on the way from a to b (its height too).
    CHECK(std::min(std::abs(std::abs(q.x()) - hx), std::abs(std::abs(q.y()) - hy)) < 1e-9);
    CHECK(std::abs(q.x()) <= hx + 1e-9);
    CHECK(std::abs(q.y()) <= hy + 1e-9);
    const Eigen::Vector3d ab = b_bin - a_bin;
    const double u = (q - a_bin).dot(ab) / ab.squaredNorm();
    CHECK(u >= -1e-9);
    CHECK(u <= 1 + 1e-9);
    CHECK((a_bin + u * ab - q).norm() < 1e-9);
  }
  CHECK(found > 500);
  Eigen::Vector3d at;
  CHECK_FALSE(wallCrossing(Eigen::Vector3d(std::nan(""), 0, 0), T.translation(), bin, at));
}

TEST_CASE("The safe pose over generated approaches is up the cup's axis within its reach or straight above - never off both (seeded)") {
  const BinGeometry bin;  // inner 0.6 x 0.4, walls 0.25 high, centred at x 0.65
  const GripperConfig g;
  constexpr double kMinRise = 0.04, kMaxAlong = 0.15;
  Rng rng(4242);
  int on_axis = 0, straight_up = 0, kept = 0;
  for (int i = 0; i < 3000; ++i) {
    CAPTURE(i);
    // A cup tilted up to 70 deg about a random horizontal axis, somewhere over or in the bin.
    const double yaw = rng.uniform(0, 2 * M_PI), tilt = deg2rad(rng.uniform(0, 70));
    const Eigen::Vector3d about(std::cos(yaw), std::sin(yaw), 0);
    Pose above = Pose::Identity();
    above.linear() = Eigen::AngleAxisd(tilt, about).toRotationMatrix() * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
    above.translation() = Eigen::Vector3d(rng.uniform(0.3, 1.0), rng.uniform(-0.25, 0.25), rng.uniform(0.0, 0.3));
    const double safe_z = rng.uniform(0.0, 0.4);
    const Pose safe = safePoseOver(above, safe_z, kMinRise, kMaxAlong, bin, g);
    REQUIRE(safe.matrix().allFinite());
    CHECK(safe.linear().isApprox(above.linear(), 1e-12));  // never turns
    const Eigen::Vector3d z = above.linear().col(2), d = above.translation() - safe.translation();
    const double rise = safe_z - above.translation().z();
    if (rise < kMinRise) {
      CHECK(d.norm() == 0.0);
      ++kept;
      continue;
    }
    CHECK(safe.translation().z() == Approx(safe_z).margin(1e-12));
    const double along = rise / -z.z();
    const bool fits = -z.z() > 1e-3 && along <= kMaxAlong;
    Pose axial = above;
    axial.translation() -= along * z;
    const bool axial_clear = fits && firstWallHit(axial, {above}, bin, g, nullptr, 0.005) < 0;
    if ((d - d.dot(z) * z).norm() < 1e-9 && d.norm() > 1e-9) {  // up the axis
      ++on_axis;
      CHECK(fits);
      CHECK(d.norm() <= kMaxAlong + 1e-9);
      CHECK(firstWallHit(safe, {above}, bin, g, nullptr, 0.005) < 0);
    } else {  // straight above, only where the axis is out of reach or blocked by a wall
      ++straight_up;
      CHECK(d.head<2>().norm() < 1e-12);
      CHECK_FALSE(axial_clear);
    }
  }
  CHECK(on_axis > 300);
  CHECK(straight_up > 300);
  CHECK(kept > 300);
  // Poses and heights nobody chose: an answer in bounded time, the approach pose itself when
  // it cannot be judged, never a turn.
  const double odd[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                        -std::numeric_limits<double>::infinity(), 1e300, -1e300, 0.0};
  for (const double v : odd) {
    for (int field = 0; field < 4; ++field) {
      CAPTURE(v, field);
      Pose above = Pose::Identity();
      above.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
      above.translation() = Eigen::Vector3d(0.65, 0.0, 0.1);
      double safe_z = 0.2;
      if (field < 3) above.translation()[field] = v;
      else safe_z = v;
      const Pose safe = safePoseOver(above, safe_z, kMinRise, kMaxAlong, bin, g);
      CHECK(safe.linear().isApprox(above.linear(), 1e-12));
      if (!std::isfinite(v))
        for (int k = 0; k < 3; ++k)  // the approach pose itself (not a number where it was not)
          CHECK((safe.translation()[k] == above.translation()[k] || (std::isnan(safe.translation()[k]) && std::isnan(above.translation()[k]))));
      else CHECK(safe.translation().z() >= above.translation().z());
    }
  }
}

TEST_CASE("Segment distance agrees with a dense sampling over generated segment pairs") {
  Rng rng(31);
  for (int i = 0; i < 2000; ++i) {
    auto v = [&] { return Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)); };
    const Eigen::Vector3d a0 = v(), b0 = v();
    // Now and then degenerate (a point) or parallel.
    const Eigen::Vector3d a1 = rng.uniform(0, 1) < 0.1 ? a0 : v();
    const Eigen::Vector3d b1 = rng.uniform(0, 1) < 0.1 ? Eigen::Vector3d(b0 + (a1 - a0)) : v();
    double best = 1e9;
    for (int s = 0; s <= 200; ++s)
      for (int t = 0; t <= 200; ++t)
        best = std::min(best, ((a0 + (a1 - a0) * (s / 200.0)) - (b0 + (b1 - b0) * (t / 200.0))).norm());
    const double d = segmentDistance(a0, a1, b0, b1);
    CHECK(d <= best + 1e-9);
    CHECK(d >= best - 0.02);  // the sampling's own step
  }
}

TEST_CASE("In-process: a pick planned during the place motion is the one a check after the place would choose - never from a stale bin") {
  // The same seeded bins with the next pick chosen while the arm places and after it: the same
  // objects picked in the same order at the same contacts (the plan saw the bin after the last
  // pick: the part just placed gone, what it touched marked as changed), the same looks.
  for (const uint64_t seed : {2ull, 5ull}) {
    CAPTURE(seed);
    auto run = [&](bool ahead) {
      Cell c(testConfig({"sim.objects=10", "sim.mix=mixed", "sim.seed=" + std::to_string(seed),
                         std::string("controller.plan_during_place=") + (ahead ? "true" : "false")}));
      CHECK(c.run() == State::Done);
      CHECK(c.remaining() == 0);
      return std::make_pair(c.journalLines(), c.ctl->stats());
    };
    const auto [ahead, ahead_stats] = run(true);
    const auto [after, after_stats] = run(false);
    CHECK(ahead_stats.planned_during_place == ahead_stats.picked);  // each place chose what came next
    CHECK(after_stats.planned_during_place == 0);
    CHECK(ahead_stats.scans == after_stats.scans);
    CHECK(ahead_stats.disturbances_detected == after_stats.disturbances_detected);
    CHECK(ahead_stats.isolated_picks == after_stats.isolated_picks);
    REQUIRE(ahead.size() == after.size());
    for (std::size_t i = 0; i < ahead.size(); ++i) {
      CAPTURE(i);
      CHECK(ahead[i]["success"] == after[i]["success"]);
      CHECK(ahead[i]["centroid_m"] == after[i]["centroid_m"]);
      CHECK(ahead[i].value("pick_pose_kuka", nlohmann::json()) == after[i].value("pick_pose_kuka", nlohmann::json()));
      CHECK(ahead[i]["attempts"] == after[i]["attempts"]);
    }
  }
}

TEST_CASE("In-process: the camera looks before a pick only when something picked since was near it") {
  for (const double gap : {1.0, 0.0}) {
    CAPTURE(gap);
    Cell c(testConfig({"sim.objects=12", "sim.mix=mixed", "controller.disturbance_gap_m=" + std::to_string(gap)}));
    CHECK(c.run() == State::Done);
    CHECK(c.remaining() == 0);
    if (gap >= 1.0) CHECK(c.ctl->stats().isolated_picks == 0);  // everything is near: always a look
    else CHECK(c.ctl->stats().isolated_picks > 0);              // touching only: most picks go on at once
  }
}

TEST_CASE("In-process: the cup descends onto each part along its axis and lifts off it in a straight line, turned the least from the place pose") {
  // Every motion the cell sent, rebuilt as the endpoint builds it: the last
  // approach_distance + press_depth before a press are on the cup's own axis, the same length
  // after it on one line (the approach back, or straight up beside a wall); the corners around
  // them are rounded (the arm does not stop at the approach pose).
  const CellConfig cfg = testConfig({"sim.objects=12", "sim.mix=mixed", "sim.seed=4"});
  Cell c(cfg);
  REQUIRE(c.run() == State::Done);
  const Pose T_E_T = cfg.frames.T_E_T.pose();
  const double straight = cfg.controller.approach_distance_m + cfg.controller.press_depth_m;
  const Eigen::Matrix3d place = (cfg.controller.place_pose.pose() * T_E_T).linear();
  const auto& motions = c.robot.motions();
  int presses = 0, lifts = 0, rounded = 0;
  for (std::size_t m = 0; m < motions.size(); ++m) {
    const std::vector<Pose>& t = motions[m];
    std::vector<rsi::SegmentOptions> o = c.robot.legsLog()[m];
    if (o.empty()) o.resize(t.size());  // a motion sent without options (the sweep): stops at each
    REQUIRE(o.size() == t.size());
    rsi::Trajectory tr;
    REQUIRE(tr.build(c.robot.startsLog()[m], t.data(), static_cast<int>(t.size()), cfg.rsi.limits, 1, o.data()));
    // The cup's line through `end_flange` towards `other` (the press: its own axis).
    auto checkLine = [&](const Pose& end_flange, const Pose& other_flange, bool tail) {
      const Pose end = end_flange * T_E_T;
      const Eigen::Vector3d axis = (end.translation() - (other_flange * T_E_T).translation()).normalized();
      double on_line = 0;  // the longest stretch next to the press seen on the line
      for (double ts = 0; ts <= tr.duration() + 1e-9; ts += 0.001) {
        const Pose p = tr.sample(tail ? tr.duration() - ts : ts) * T_E_T;
        const Eigen::Vector3d d = p.translation() - end.translation();
        const double along = -d.dot(axis);  // back from the press, along the cup's axis
        if ((d + along * axis).norm() > 1e-5 || Eigen::AngleAxisd(p.linear().transpose() * end.linear()).angle() > 1e-6) {
          INFO("motion " << m << (tail ? " press" : " lift") << ", " << t.size() << " targets, off the line by " << (d + along * axis).norm()
                         << " m, turned " << Eigen::AngleAxisd(p.linear().transpose() * end.linear()).angle() << " rad at " << along << " m");
          CHECK(on_line >= straight - 1e-6);
          break;
        }
        on_line = std::max(on_line, along);
      }
      CHECK(on_line >= straight - 1e-6);
    };
    // A press: the last leg keeps a straight tail (or the whole descent is one line).
    const bool press = o.back().straight_tail_m > 0;
    if (press) {
      ++presses;
      CHECK(o.back().straight_tail_m == Approx(straight));
      checkLine(t.back(), t.size() > 1 ? t[t.size() - 2] : c.robot.startsLog()[m], true);
      // Along the cup's own axis.
      const Pose prev = (t.size() > 1 ? t[t.size() - 2] : c.robot.startsLog()[m]) * T_E_T;
      CHECK((t.back() * T_E_T).linear().col(2).dot((t.back() * T_E_T).translation() - prev.translation()) > 0);
      const Pose cup = t.back() * T_E_T;
      // Turned the least: the cup's turn from the place pose is its tilt alone.
      const double turn = Eigen::AngleAxisd(place.transpose() * cup.linear()).angle();
      const double tilt = std::acos(std::clamp(place.col(2).dot(cup.linear().col(2)), -1.0, 1.0));
      CHECK(turn == Approx(tilt).margin(1e-6));
      rounded += tr.blendedSeconds() > 0 ? 1 : 0;
    }
    if (o.front().straight_head_m > 0) {
      ++lifts;
      CHECK(o.front().straight_head_m == Approx(straight));
      checkLine(c.robot.startsLog()[m], t.front(), false);  // backing off along the approach, or straight up
    }
  }
  CHECK(presses >= static_cast<int>(c.ctl->stats().pick_attempts));  // every descent onto a part
  CHECK(lifts >= 1);
  CHECK(rounded >= 1);  // and the corners before them were rounded
}

TEST_CASE("In-process: a tilted pick comes down its own axis from the safe height in one line - within the rod's length") {
  // The safe pose of a pick is on the approach's line where the cup's way down it stays inside
  // the rod's place at the contact: the motion's last two targets are then the safe pose and
  // the press (the approach pose between them is no corner). Straight above the approach pose
  // only where that line would be longer than the rod or the rod would meet a wall.
  const CellConfig cfg = testConfig({"sim.objects=14", "sim.mix=mixed", "sim.seed=3"});
  Cell c(cfg);
  REQUIRE(c.run() == State::Done);
  const Pose T_E_T = cfg.frames.T_E_T.pose();
  const double safe_z = cfg.bin.T_B_bin.pose().translation().z() + cfg.controller.safe_height_m - T_E_T.translation().norm();
  constexpr double kLeadM = 0.04;  // the approach pose's lead before the straight part (the corner's room)
  const double approach = cfg.controller.approach_distance_m + kLeadM + cfg.controller.press_depth_m;  // press to approach pose
  int tilted = 0, down_axis = 0;
  const auto& motions = c.robot.motions();
  for (std::size_t m = 0; m < motions.size(); ++m) {
    const std::vector<Pose>& t = motions[m];
    const std::vector<rsi::SegmentOptions>& o = c.robot.legsLog()[m];
    if (o.empty() || !(o.back().straight_tail_m > 0) || t.size() < 2) continue;  // not a press
    const Pose cup = t.back() * T_E_T, prev = t[t.size() - 2] * T_E_T;
    const Eigen::Vector3d z = cup.linear().col(2), d = cup.translation() - prev.translation();
    const double tilt = rad2deg(std::acos(std::clamp(-z.z(), -1.0, 1.0)));
    if (tilt < 5) continue;
    ++tilted;
    CAPTURE(m, tilt);
    REQUIRE((d - d.dot(z) * z).norm() < 1e-6);  // the last corner is on the cup's axis
    CHECK(d.dot(z) > 0);
    CHECK(d.norm() <= cfg.gripper.rod_length_m + cfg.controller.press_depth_m + 1e-6);  // inside the rod's place
    if (std::abs(prev.translation().z() - safe_z) < 1e-6) {
      if (d.norm() > approach + 1e-3) ++down_axis;  // the safe pose, on the line
      continue;
    }
    // Else the corner is the approach pose itself: above the safe height, or less than its
    // lead below it (a safe pose a few millimetres higher would be a segment of nothing).
    CHECK(d.norm() == Approx(approach).margin(1e-6));
    CHECK(safe_z - prev.translation().z() < kLeadM);
  }
  CHECK(tilted >= 1);
  CHECK(down_axis >= 1);
}

TEST_CASE("In-process: a motion the robot refuses faults with the robot's reason") {
  Cell c(testConfig());
  c.robot.refuseMotions("target 0 is outside the workspace box");
  CHECK(c.run() == State::Fault);
  CHECK(c.ctl->stats().fault == "the robot refused the motion: target 0 is outside the workspace box");
  CHECK(c.robot.counters().motions == 0);
}

TEST_CASE("In-process: a journal write error holds the robot and keeps the record until it is written") {
  Cell c(testConfig({"sim.objects=2"}));
  c.journal.injectWriteFailures(3);  // the first pick's record fails three times, then the disk is back
  CHECK(c.run() == State::Done);
  CHECK(c.ctl->stats().picked == 2);
  CHECK(c.ctl->stats().journal_write_errors == 1);
  CHECK(c.journal.pendingCount() == 0);
  CHECK(c.journal.counters().write_errors == 3);
  // Both records are on disk, numbered in order; the half-written attempt is a torn line that
  // a reader skips.
  const JournalState again = readJournal(c.cfg.controller.journal);
  CHECK(again.segment.picks == 2);
  CHECK(again.segment.torn_lines == 3);  // each failed attempt left half a line
  CHECK(c.robot.counters().holds >= 2);  // held while the write failed (and at the end)
}

TEST_CASE("In-process: a stop while the journal cannot be written ends the run, the record in the log") {
  Cell c(testConfig({"sim.objects=1"}));
  c.journal.injectWriteFailures(1000000);
  c.robot.onCycle([&](FakeRobot&) {
    if (c.ctl->stats().journal_write_errors > 0) c.stop.store(true);
  });
  CHECK(c.run() == State::Fault);
  CHECK(c.journal.pendingCount() == 1);
  CHECK_THAT(c.journal.pendingText(), Catch::Contains("\"success\":true"));
}

TEST_CASE("Journal: a last record without its newline, and torn lines, are not glued to the next record") {
  const std::string path = tempPath("torn.jsonl");
  {
    std::ofstream out(path);
    out << "{\"success\":true,\"pick\":1}\n{\"success\":tr\n{\"success\":false}";  // torn middle, no final newline
  }
  {
    Journal j(path);
    CHECK(j.counters().picks == 1);
    CHECK(j.counters().failures == 1);
    CHECK(j.counters().torn_lines == 1);
    REQUIRE(j.append("{\"success\":true,\"pick\":2}", true));
  }
  const Journal j(path);
  CHECK(j.counters().picks == 2);
  CHECK(j.counters().failures == 1);
  CHECK(j.counters().torn_lines == 1);
  std::filesystem::remove(path);
}

TEST_CASE("Journal: a path that is not a regular file is refused with the reason") {
  CHECK_THROWS_WITH(Journal("/tmp"), Catch::Contains("not a regular file"));
}

TEST_CASE("Journal: one writer at a time - a second one is refused while the first holds it, and may open it after") {
  const std::string path = tempPath("locked.jsonl");
  std::filesystem::remove(path);
  {
    Journal first(path);
    CHECK_THROWS_WITH(Journal(path), Catch::Contains("in use by another process"));
    // A child process (another cell-controller) is refused as well.
    const pid_t pid = fork();
    if (pid == 0) {
      try {
        Journal second(path);
        _exit(0);
      } catch (...) {
        _exit(3);
      }
    }
    int st = 0;
    waitpid(pid, &st, 0);
    CHECK(WEXITSTATUS(st) == 3);
    REQUIRE(first.append("{\"success\":true,\"pick\":1}", true));
  }
  Journal again(path);  // the first one closed: the lock went with it
  CHECK(again.counters().picks == 1);
  std::filesystem::remove(path);
}

TEST_CASE("Journal: one segment per bin - the same unfinished bin resumes, a finished or fresh one starts anew") {
  const std::string path = tempPath("segments.jsonl");
  std::filesystem::remove(path);
  {
    Journal j(path);
    CHECK_FALSE(j.openBin("bin A", false));  // nothing to resume
    REQUIRE(j.append("{\"success\":true,\"pick\":1}", true));
    REQUIRE(j.append("{\"success\":false,\"pick\":2}", false));
    CHECK(j.nextPick() == 2);
  }
  {
    Journal j(path);  // a restart on the same bin (a real cell after a crash): resumed
    CHECK(j.openBin("bin A", false));
    CHECK(j.counters().picks == 1);
    CHECK(j.counters().attempts == 2);
    CHECK(j.nextPick() == 2);
    REQUIRE(j.append("{\"success\":true,\"pick\":2}", true));
    REQUIRE(j.finishBin());
  }
  {
    Journal j(path);  // the same id after the bin was emptied: a new segment
    CHECK_FALSE(j.openBin("bin A", false));
    CHECK(j.counters().picks == 0);
    CHECK(j.nextPick() == 1);
    CHECK(j.state().segments == 2);
  }
  {
    Journal j(path);
    CHECK_FALSE(j.openBin("bin B", false));  // another bin
    CHECK(j.state().segments == 3);
    CHECK_FALSE(j.openBin("bin B", true));  // declared fresh (the simulated cell, cellctl new-bin)
    CHECK(j.state().segments == 4);
  }
  const JournalState st = readJournal(path);
  CHECK(st.records == 3);  // headers and events are not pick records
  CHECK(st.segments == 4);
  CHECK(st.bin == "bin B");
  std::filesystem::remove(path);
}

TEST_CASE("Journal: a part on the gripper is remembered across restarts until it is acknowledged") {
  const std::string path = tempPath("gripper.jsonl");
  std::filesystem::remove(path);
  {
    Journal j(path);
    j.openBin("bin A", false);
    REQUIRE(j.markPartOnGripper("robot link lost during motion"));
    CHECK(j.partOnGripper());
  }
  {
    Journal j(path);
    CHECK(j.partOnGripper());
    CHECK(j.gripperReason() == "robot link lost during motion");
    REQUIRE(j.ackGripper("test"));
    CHECK_FALSE(j.partOnGripper());
  }
  CHECK_FALSE(readJournal(path).part_on_gripper);
  std::filesystem::remove(path);
}

TEST_CASE("Watchdog: WATCHDOG=1 while the state machine beats, none once a state hangs - within 3/4 of the interval") {
  // A NOTIFY_SOCKET of the test's own; the feeder is looked at with the test's times, so what
  // is checked is the rule, not how the scheduler ran.
  const std::string path = tempPath("notify.sock");
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", path.c_str());
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  ::setenv("NOTIFY_SOCKET", path.c_str(), 1);
  const int64_t interval_ns = 2'000'000'000;  // WatchdogSec=2s
  int64_t heartbeat = 0;
  bool faulted = false, stopping = false;
  WatchdogFeeder f(static_cast<uint64_t>(interval_ns / 1000),
                   {[&] { return heartbeat; }, [&] { return !faulted; }, [&] { return stopping; }, {}});
  auto received = [&] {
    std::vector<std::string> out;
    char buf[256];
    for (ssize_t n; (n = ::recv(fd, buf, sizeof buf - 1, MSG_DONTWAIT)) > 0;) out.emplace_back(buf, static_cast<std::size_t>(n));
    return out;
  };
  // 10 s of a healthy loop that beats every 100 ms: a ping every second (half the interval).
  const int64_t step = 50'000'000;
  int64_t t = 1'000'000'000;
  uint64_t pings = 0;
  for (; t < 11'000'000'000; t += step) {
    if (t % 100'000'000 == 0) heartbeat = t;
    pings += f.check(t) ? 1 : 0;
  }
  CHECK(pings == 10);
  CHECK(received() == std::vector<std::string>(10, "WATCHDOG=1"));
  // The state hangs: the heartbeat stays; the pings stop once it is 3/4 of the interval old.
  const int64_t hung_at = heartbeat;
  int64_t last_ping = 0;
  for (; t < 21'000'000'000; t += step)
    if (f.check(t)) last_ping = t;
  CHECK(last_ping < hung_at + interval_ns * 3 / 4);
  CHECK(received().size() <= 2);  // at most two pings, a second apart, inside those 1.5 s
  // So systemd ends a hung daemon at most 1.5 s + WatchdogSec after its last sign of life.
  // It comes back, then faults: no pings from a faulted cell either.
  heartbeat = t;
  CHECK(f.check(t));
  faulted = true;
  heartbeat = t + interval_ns;
  CHECK_FALSE(f.check(t + interval_ns));
  stopping = true;
  f.check(t + interval_ns + step);
  const auto tail = received();
  CHECK(std::count(tail.begin(), tail.end(), "STOPPING=1") == 1);
  ::unsetenv("NOTIFY_SOCKET");
  ::close(fd);
  ::unlink(path.c_str());
}

TEST_CASE("CellWait: every wait beats - a virtual clock that nobody advances is an error, not a hang") {
  ManualClock frozen(5);
  CellWait w(frozen, 0.3);
  const int64_t b0 = w.heartbeatNs();
  CHECK_THROWS_AS(
      [&] {
        for (int i = 0; i < 1000; ++i) w.sleepMs(1);  // each gives up after 100 ms of real time
      }(),
      ClockStopped);
  CHECK(w.heartbeatNs() > b0);
  // A clock that moves is never an error, however slowly: this one moves 1 ns per sleep, never
  // as far as asked, and a real second passes in sleeps without a throw.
  struct Crawling final : Clock {
    mutable int64_t t = 0;
    int64_t nowNs() const override { return t; }
    void sleepUntilNs(int64_t) const override {
      ++t;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  } crawling;
  CellWait m(crawling, 0.3);
  CHECK_NOTHROW([&] {
    for (int i = 0; i < 100; ++i) m.sleepMs(1);
  }());
  CHECK(crawling.t == 100);
}

TEST_CASE("Axis speed caps, seeded paths: at the cap no axis exceeds its limit, and a turn near the wrist's singularity is slow") {
  rsi::KinematicsConfig kc;
  const rsi::Kinematics k(kc);
  Rng rng(77);
  int capped = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Pose a = poseFromXyzAbc({rng.uniform(0.45, 0.85), rng.uniform(-0.3, 0.3), rng.uniform(0.3, 0.9)}, {rng.uniform(-60, 60), 0, 180});
    const Pose b = poseFromXyzAbc({rng.uniform(0.45, 0.85), rng.uniform(-0.3, 0.3), rng.uniform(0.3, 0.9)}, {rng.uniform(-60, 60), 0, 180});
    rsi::Joints qa{};
    if (k.inverse(a, kc.reference_deg, qa) != rsi::IkStatus::Ok) continue;
    std::vector<double> per;
    const double cap = axisSpeedCap(k, a, qa, {b}, kc.max_speed_dps, 0.02, &per);
    REQUIRE(per.size() == 1);
    CHECK(per[0] == cap);
    if (!std::isfinite(cap)) continue;
    ++capped;
    // Walk the path finer than the cap was computed at: at the cap speed, each axis's speed
    // stays within its limit (up to the coarser sampling's error).
    const double len = (b.translation() - a.translation()).norm();
    const int n = std::max(4, static_cast<int>(len / 0.002));
    rsi::Joints q = qa;
    double worst = 0;
    for (int s = 1; s <= n; ++s) {
      rsi::Joints next{};
      if (k.inverse(interpolate(a, b, static_cast<double>(s) / n), q, next) != rsi::IkStatus::Ok) break;
      const double dt = (len / n) / cap;
      for (std::size_t i = 0; i < 6; ++i) worst = std::max(worst, std::abs(next[i] - q[i]) / dt / kc.max_speed_dps[i]);
      q = next;
    }
    CHECK(worst <= 1.25);
  }
  CHECK(capped > 100);
  // Flange down, passing over the base axis's neighbourhood makes A1/A4/A6 turn fast: a lower cap
  // than the same length far out.
  const Pose far0 = poseFromXyzAbc({0.8, -0.05, 0.5}, {0, 0, 180}), far1 = poseFromXyzAbc({0.8, 0.05, 0.5}, {0, 0, 180});
  const Pose near0 = poseFromXyzAbc({0.25, -0.05, 0.5}, {0, 0, 180}), near1 = poseFromXyzAbc({0.25, 0.05, 0.5}, {0, 0, 180});
  rsi::Joints qf{}, qn{};
  REQUIRE(k.inverse(far0, kc.reference_deg, qf) == rsi::IkStatus::Ok);
  if (k.inverse(near0, kc.reference_deg, qn) == rsi::IkStatus::Ok)
    CHECK(axisSpeedCap(k, near0, qn, {near1}, kc.max_speed_dps) < axisSpeedCap(k, far0, qf, {far1}, kc.max_speed_dps));
}

TEST_CASE("A wrist that would run into A6's limit on a straight line is a branch change: the path is refused, saying so") {
  // The inverse kinematics gives the valid branch nearest the joints before: past A6's limit
  // that is the other wrist branch (A4 and A6 half a turn away) or A6 a turn back, a jump no arm
  // can make on a straight line.
  rsi::KinematicsConfig kc;
  const rsi::Kinematics k(kc);
  const rsi::Joints q0{0, -90, 90, 0, 60, 335};
  REQUIRE(k.check(q0) == rsi::IkStatus::Ok);
  const Pose a = k.forward(q0);
  int refused = 0, passed = 0;
  for (const double turn : {30.0, -30.0}) {
    CAPTURE(turn);
    Pose b = a;
    b.linear() = a.linear() * Eigen::AngleAxisd(deg2rad(turn), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const ReachCheck r = checkReach(k, a, q0, {b});
    std::optional<rsi::Joints> end;
    axisSpeedCap(k, a, q0, {b}, kc.max_speed_dps, 0.02, nullptr, &end);
    if (r.ok) {
      ++passed;
      CHECK(std::abs(r.joints[5] - q0[5]) == Approx(30.0).margin(0.5));  // A6 takes the turn
      // The joints a motion ends with, as the controller keeps them for the next one.
      REQUIRE(end.has_value());
      for (std::size_t i = 0; i < 6; ++i) CHECK((*end)[i] == Approx(r.joints[i]).margin(1e-9));
    } else {
      ++refused;
      CHECK(r.branch_change);
      CHECK(r.jump_axis >= 3);
      CHECK(r.reason().find("wrist") != std::string::npos);
    }
  }
  CHECK(refused == 1);  // towards the limit
  CHECK(passed == 1);   // away from it
  // A path that does not solve (out of reach, not a number) ends with no joints to keep.
  std::optional<rsi::Joints> end = q0;
  axisSpeedCap(k, a, q0, {poseFromXyzAbc({5.0, 0.0, 0.5}, {0, 0, 180})}, kc.max_speed_dps, 0.02, nullptr, &end);
  CHECK_FALSE(end.has_value());
  Pose nan_pose = a;
  nan_pose.translation().x() = std::numeric_limits<double>::quiet_NaN();
  end = q0;
  axisSpeedCap(k, a, q0, {nan_pose}, kc.max_speed_dps, 0.02, nullptr, &end);
  CHECK_FALSE(end.has_value());
}

namespace {
// A pause asked for from the robot's own cycle (on the controller's thread: where it falls is
// deterministic) when `when` first holds; the operator, on another thread, waits for Paused,
// says a new bin when asked to, and resumes. What the cell did around it is recorded on the
// controller's thread.
struct PauseProbe {
  std::function<bool(const FakeRobot&, State)> when;
  bool new_bin = false;
  // Recorded:
  bool fired = false;
  int64_t asked_ns = -1, paused_ns = -1;
  std::size_t motions_at_ask = 0, motions_at_pause = 0, motions_at_resume = 0;
  Pose held_at = Pose::Identity();
  State held_in = State::Init;
  bool vacuum_when_held = false;
  std::string resumed_why;
  std::vector<std::pair<State, std::string>> after_resume;  ///< the transitions after the resume
  bool resumed = false;
};

State runPaused(Cell& c, PauseProbe& p) {
  std::atomic<bool> pause{false}, new_bin{false}, finished{false};
  CellObserver obs;
  obs.on_transition = [&](State from, State to, const std::string& why) {
    if (to == State::Paused && p.paused_ns < 0) {
      p.paused_ns = c.robot.nowNs();
      p.held_at = c.robot.state().actual;
      p.motions_at_pause = c.robot.motions().size();
      p.held_in = from;
      p.vacuum_when_held = c.robot.counters().vacuum_on > 0 && c.robot.state().vacuum_sensor;
    }
    if (p.resumed) p.after_resume.emplace_back(to, why);
    if (from == State::Paused && p.paused_ns >= 0 && !p.resumed) {
      p.resumed = true;
      p.resumed_why = why;
      p.motions_at_resume = c.robot.motions().size();
    }
  };
  c.observe(obs);
  c.robot.onCycle([&](FakeRobot& r) {
    if (!p.fired && p.when(r, c.ctl->state())) {
      p.fired = true;
      p.asked_ns = r.nowNs();
      p.motions_at_ask = r.motions().size();
      pause.store(true);
    }
  });
  std::thread op([&] {
    // Bounded only so that a broken cell fails instead of hanging.
    const auto t0 = std::chrono::steady_clock::now();
    while (c.ctl->state() != State::Paused && !finished.load() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (finished.load()) return;  // the moment never came
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (p.new_bin) new_bin.store(true);
    pause.store(false);
  });
  CellController::Controls controls;
  controls.pause = &pause;
  controls.new_bin = &new_bin;
  controls.new_bin_id = [] { return std::string("bin B"); };
  const State end = c.ctl->run(c.stop, controls);
  finished.store(true);
  op.join();
  return end;
}

double poseGap(const Pose& a, const Pose& b) {
  return (a.translation() - b.translation()).norm() + 0.1 * Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}

// A motion (not the sweep) on its way, `cycles` cycles after it began, in state `in`.
std::function<bool(const FakeRobot&, State)> midMotion(State in, std::size_t nth_motion, int cycles) {
  auto since = std::make_shared<std::pair<std::size_t, int>>(0, 0);
  return [=](const FakeRobot& r, State s) {
    if (r.state().motion != MotionStatus::Moving || r.speedCaps().empty() || r.speedCaps().back() > 0) return false;
    if (r.motions().size() != since->first) *since = {r.motions().size(), 0};
    if (s != in || r.motions().size() < nth_motion) return false;
    return ++since->second >= cycles;
  };
}
}  // namespace

TEST_CASE("Held motion: the segment the arm was held on, and the ways on and back, over generated paths") {
  Rng rng(424242);
  int checked = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const int n = 1 + static_cast<int>(rng.uniform(0, 6));
    auto randomPose = [&] {
      return poseFromXyzAbc({rng.uniform(0.3, 1.0), rng.uniform(-0.4, 0.4), rng.uniform(0.1, 0.8)},
                            {rng.uniform(-180, 180), rng.uniform(-30, 30), rng.uniform(150, 210)});
    };
    const Pose start = randomPose();
    std::vector<Pose> targets;
    std::vector<rsi::SegmentOptions> opts(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      targets.push_back(randomPose());
      opts[static_cast<std::size_t>(i)].via = i + 1 < n && rng.uniform(0, 1) < 0.5;
      opts[static_cast<std::size_t>(i)].cap_mps = rng.uniform(0, 1) < 0.5 ? rng.uniform(0.05, 0.5) : 0.0;
    }
    const int k = static_cast<int>(rng.uniform(0, n - 1e-9));
    const double f = rng.uniform(0.05, 0.95);
    const Pose& a = k == 0 ? start : targets[static_cast<std::size_t>(k - 1)];
    const Pose& b = targets[static_cast<std::size_t>(k)];
    Pose at = Pose::Identity();
    at.translation() = a.translation() + f * (b.translation() - a.translation()) + Eigen::Vector3d(rng.normal(0, 1e-5), rng.normal(0, 1e-5), 0);
    at.linear() = Eigen::Quaterniond(a.linear()).slerp(f, Eigen::Quaterniond(b.linear())).toRotationMatrix();
    // Another segment passing as close as this one is ambiguous by nature: not counted.
    bool ambiguous = false;
    Pose from = start;
    for (int i = 0; i < n; ++i) {
      if (i != k && segmentDistance(from.translation(), targets[static_cast<std::size_t>(i)].translation(), at.translation(),
                                    at.translation()) < 0.005)
        ambiguous = true;
      from = targets[static_cast<std::size_t>(i)];
    }
    if (ambiguous) continue;
    ++checked;
    REQUIRE(heldSegment(start, targets, at) == k);
    // On: the targets not reached, with their options, stopping at the last.
    const HeldWay on = wayForward(targets, opts, k);
    REQUIRE(on.targets.size() == static_cast<std::size_t>(n - k));
    REQUIRE(on.options.size() == on.targets.size());
    for (int i = k; i < n; ++i) {
      CHECK(poseGap(on.targets[static_cast<std::size_t>(i - k)], targets[static_cast<std::size_t>(i)]) < 1e-12);
      CHECK(on.options[static_cast<std::size_t>(i - k)].cap_mps == opts[static_cast<std::size_t>(i)].cap_mps);
    }
    CHECK_FALSE(on.options.back().via);
    // Back: the waypoints passed in reverse, then the start; no blend; each leg at its
    // segment's cap.
    const HeldWay back = wayBack(start, targets, opts, k);
    REQUIRE(back.targets.size() == static_cast<std::size_t>(k + 1));
    CHECK(poseGap(back.targets.back(), start) < 1e-12);
    for (int j = 0; j < k; ++j) CHECK(poseGap(back.targets[static_cast<std::size_t>(j)], targets[static_cast<std::size_t>(k - 1 - j)]) < 1e-12);
    for (int j = 0; j <= k; ++j) {
      CHECK_FALSE(back.options[static_cast<std::size_t>(j)].via);
      CHECK(back.options[static_cast<std::size_t>(j)].cap_mps == opts[static_cast<std::size_t>(k - j)].cap_mps);
    }
  }
  CHECK(checked > 1500);
  // At a waypoint itself the arm has reached it: the way on starts with the next one.
  const Pose s0 = poseFromXyzAbc({0.5, 0, 0.5}, {0, 0, 180}), t0 = poseFromXyzAbc({0.6, 0, 0.5}, {0, 0, 180}),
             t1 = poseFromXyzAbc({0.6, 0.1, 0.5}, {0, 0, 180});
  CHECK(heldSegment(s0, {t0, t1}, t0) == 1);
  CHECK(heldSegment(s0, {t0, t1}, s0) == 0);
  CHECK(heldSegment(s0, {}, s0) == 0);
}

TEST_CASE("In-process: a pause holds the arm on its way within the ramp, and resume goes on along the same path") {
  // Paused in the approach to the first pick, 40 cycles (0.16 s) into it.
  Cell c(testConfig({"sim.objects=3"}));
  PauseProbe p;
  p.when = midMotion(State::Pick, 1, 40);
  REQUIRE(runPaused(c, p) == State::Done);
  REQUIRE(p.fired);
  REQUIRE(p.paused_ns >= 0);
  CHECK(p.held_in == State::Pick);
  // Paused on the cell's clock within the hold's ramp (0.1 s here), not at the motion's end.
  CHECK(static_cast<double>(p.paused_ns - p.asked_ns) * 1e-9 < 0.3);
  const std::size_t m = p.motions_at_ask - 1;  // the motion held
  const auto& held_targets = c.robot.motions()[m];
  CHECK(p.motions_at_pause == p.motions_at_ask);   // nothing else was sent before Paused
  CHECK(p.motions_at_resume == p.motions_at_ask);  // nor while paused
  CHECK(poseGap(p.held_at, held_targets.back()) > 0.005);
  CHECK(poseGap(p.held_at, c.robot.startsLog()[m]) > 0.005);
  CHECK(p.resumed_why == "resumed");
  // The next motion starts where the arm was held and goes through the rest of the same
  // waypoints to the same end.
  REQUIRE(c.robot.motions().size() > m + 1);
  const auto& on = c.robot.motions()[m + 1];
  CHECK(poseGap(c.robot.startsLog()[m + 1], p.held_at) < 1e-3);
  REQUIRE(on.size() <= held_targets.size());
  for (std::size_t i = 0; i < on.size(); ++i) CHECK(poseGap(on[i], held_targets[held_targets.size() - on.size() + i]) < 1e-12);
  // And the bin is emptied as without the pause.
  CHECK(c.remaining() == 0);
  CHECK(c.ctl->stats().picked == 3);
  CHECK(c.ctl->stats().fault.empty());
}

TEST_CASE("In-process: paused at generated moments, the cell always goes on from where it was held and empties the bin") {
  Rng rng(77);
  int held = 0;
  for (int trial = 0; trial < 8; ++trial) {
    const int cycles = 1 + static_cast<int>(rng.uniform(0, 120));
    const State in = rng.uniform(0, 1) < 0.5 ? State::Pick : State::Place;
    const std::size_t nth = 1 + static_cast<std::size_t>(rng.uniform(0, 8));
    INFO("paused " << cycles << " cycles into a motion in " << toString(in) << " from motion " << nth);
    {
      Cell c(testConfig({"sim.objects=2"}));
      PauseProbe p;
      p.when = midMotion(in, nth, cycles);
      REQUIRE(runPaused(c, p) == State::Done);
      CHECK(c.remaining() == 0);
      CHECK(c.ctl->stats().picked == 2);
      if (!p.fired || p.paused_ns < 0) continue;  // the moment never came (the motions were shorter)
      ++held;
      CHECK(static_cast<double>(p.paused_ns - p.asked_ns) * 1e-9 < 0.3);
      CHECK(p.motions_at_resume == p.motions_at_ask);
      const std::size_t m = p.motions_at_ask - 1;
      // The motion after the resume ends where the held one was going (unless the arm was held
      // at its end already).
      if (c.robot.motions().size() > m + 1 && poseGap(p.held_at, c.robot.motions()[m].back()) > 1e-6)
        CHECK(poseGap(c.robot.motions()[m + 1].back(), c.robot.motions()[m].back()) < 1e-12);
    }
  }
  CHECK(held >= 4);  // most of the moments came
}

namespace {
// A sweep from `a` to `b` is the whole line of `full`, from either end (the nearer way).
bool sweptWhole(const Pose& a, const Pose& b, const ScanSweep& full) {
  return (poseGap(a, full.start) < 1e-6 && poseGap(b, full.end) < 1e-9) ||
         (poseGap(a, full.end) < 1e-6 && poseGap(b, full.start) < 1e-9);
}
}  // namespace

TEST_CASE("In-process: a new bin said while the arm is held on its way into the bin: back out the way it came, the new bin scanned whole") {
  Cell c(testConfig({"sim.objects=3"}));
  const uint64_t segments_before = readJournal(c.cfg.controller.journal).segments;
  PauseProbe p;
  p.when = midMotion(State::Pick, 1, 60);
  p.new_bin = true;
  REQUIRE(runPaused(c, p) == State::Done);
  REQUIRE(p.paused_ns >= 0);
  CHECK_FALSE(p.vacuum_when_held);
  CHECK(p.resumed_why == "resumed with a new bin");
  const std::size_t m = p.motions_at_ask - 1;
  // The motion after the resume goes back through the waypoints passed to where the held one
  // began, stopping at each.
  REQUIRE(c.robot.motions().size() > m + 1);
  const auto& back = c.robot.motions()[m + 1];
  CHECK(poseGap(back.back(), c.robot.startsLog()[m]) < 1e-12);
  for (const auto& o : c.robot.legsLog()[m + 1]) CHECK_FALSE(o.via);
  // Then the step was left and the new bin scanned: a full sweep, from the journal's new segment.
  REQUIRE_FALSE(p.after_resume.empty());
  CHECK(p.after_resume.front().first == State::Scan);
  CHECK_THAT(p.after_resume.front().second, Catch::Contains("new bin"));
  const ScanSweep full = planSweep(c.cfg.bin, c.cfg.scan, false);
  bool swept = false;
  for (std::size_t i = m + 2; i < c.robot.motions().size() && !swept; ++i)
    if (c.robot.speedCaps()[i] > 0) {
      swept = true;
      CHECK(sweptWhole(c.robot.startsLog()[i], c.robot.motions()[i].back(), full));
    }
  CHECK(swept);
  const JournalState j = readJournal(c.cfg.controller.journal);
  CHECK(j.segments == segments_before + 1);
  CHECK(j.bin == "bin B");
  CHECK(c.remaining() == 0);  // the sim's bin was not really swapped: the fresh scan empties it
}

TEST_CASE("In-process: a new bin said while the arm is held carrying a part: the part is placed and journaled with its bin, then the new bin") {
  const CellConfig cfg = testConfig({"sim.objects=3"});
  std::filesystem::remove(cfg.controller.journal);  // a file left by an earlier process of the same pid
  Cell c(cfg);
  const uint64_t segments_before = readJournal(c.cfg.controller.journal).segments;
  PauseProbe p;
  p.when = midMotion(State::Place, 1, 60);
  p.new_bin = true;
  REQUIRE(runPaused(c, p) == State::Done);
  REQUIRE(p.paused_ns >= 0);
  CHECK(p.held_in == State::Place);
  CHECK(p.vacuum_when_held);
  const std::size_t m = p.motions_at_ask - 1;
  // On to the place.
  REQUIRE(c.robot.motions().size() > m + 1);
  CHECK(poseGap(c.robot.motions()[m + 1].back(), c.robot.motions()[m].back()) < 1e-12);
  // Then the new bin: Place -> Check (the pick journaled), then Scan for the new bin.
  REQUIRE(p.after_resume.size() >= 2);
  CHECK(p.after_resume[0].first == State::Check);
  CHECK(p.after_resume[1].first == State::Scan);
  CHECK_THAT(p.after_resume[1].second, Catch::Contains("new bin"));
  // The journal: the placed part's line in the first bin's segment, before the new header.
  std::ifstream in(c.cfg.controller.journal);
  int picks_before_header = -1, picks = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    const auto j = nlohmann::json::parse(line);
    if (j.contains("bin") && j["bin"] == "bin B") picks_before_header = picks;
    if (j.contains("success")) ++picks;
  }
  CHECK(picks_before_header == 1);
  CHECK(readJournal(c.cfg.controller.journal).segments == segments_before + 1);
  CHECK(c.remaining() == 0);
}

TEST_CASE("In-process: a new bin said under a cell paused between steps after a pick is scanned whole, never merged into the old scan") {
  Cell c(testConfig({"sim.objects=3"}));
  PauseProbe p;
  // Asked for in the place motion's last cycle (the fake arm moves 2 mm a cycle): the motion
  // ends, the step ends, and the cell pauses before the next one, with what the pick changed
  // still to be re-scanned.
  p.when = [](const FakeRobot& r, State s) {
    return s == State::Place && r.state().motion == MotionStatus::Moving &&
           (r.state().commanded.translation() - r.motions().back().back().translation()).norm() < 0.002 - 1e-9;
  };
  p.new_bin = true;
  REQUIRE(runPaused(c, p) == State::Done);
  REQUIRE(p.fired);
  REQUIRE(p.paused_ns >= 0);
  CHECK(p.held_in == State::Check);
  CHECK(p.resumed_why == "resumed with a new bin");
  REQUIRE_FALSE(p.after_resume.empty());
  const ScanSweep full = planSweep(c.cfg.bin, c.cfg.scan, false);
  bool swept = false;
  for (std::size_t i = p.motions_at_resume; i < c.robot.motions().size() && !swept; ++i)
    if (c.robot.speedCaps()[i] > 0) {
      swept = true;
      CHECK(sweptWhole(c.robot.startsLog()[i], c.robot.motions()[i].back(), full));
    }
  CHECK(swept);
  CHECK(c.remaining() == 0);
}

namespace {
// Points on the upper half of a lying cylinder (axis point `mid`, unit axis `u` level), `step` apart.
void upperSurface(const Eigen::Vector3d& mid, const Eigen::Vector3d& u, double r, double t0, double t1, double step,
                  std::vector<Eigen::Vector3f>& xyz, std::vector<int>& patch) {
  const Eigen::Vector3d side = u.cross(Eigen::Vector3d::UnitZ()).normalized();
  for (double t = t0; t <= t1; t += step)
    for (double a = -1.3; a <= 1.3; a += step / r) {
      patch.push_back(static_cast<int>(xyz.size()));
      xyz.push_back((mid + t * u + r * (std::sin(a) * side + std::cos(a) * Eigen::Vector3d::UnitZ())).cast<float>());
    }
}
// A lying cylinder's detection: axis point `mid`, level axis `u`, seen from above.
perception::Detection lying(const Eigen::Vector3d& mid, const Eigen::Vector3d& u, double r, double len) {
  perception::Detection d;
  d.kind = perception::DetectionKind::Cylinder;
  d.axis = u;
  d.approach_normal = Eigen::Vector3d::UnitZ();
  d.centroid = mid + r * Eigen::Vector3d::UnitZ();
  d.radius_m = r;
  d.length_m = len;
  return d;
}
}  // namespace

TEST_CASE("The disturbance check judges a picked part's area in 3D: its pieces go with it, a neighbour beside it stays, one moved next to it is seen, and its underside stays solid (seeded)") {
  const CellConfig cfg = testConfig();
  const CameraModel cam(cfg.camera.intrinsics.k);
  Pose T_B_C = Pose::Identity();
  T_B_C.translation() = Eigen::Vector3d(0.65, 0.0, 0.9);
  T_B_C.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();  // looking down
  const perception::DisturbanceConfig& dc = cfg.perception.disturbance;
  constexpr double kMargin = 0.005, kWith = 0.004;
  Rng rng(4242);
  int in_old_disc = 0;
  for (int trial = 0; trial < 40; ++trial) {
    CAPTURE(trial);
    // Odd trials: the third object moved right up to the part's area (it may have moved into it).
    const bool next_to = trial % 2 == 1;
    const double r = rng.uniform(0.012, 0.04), len = rng.uniform(0.1, 0.2), yaw = rng.uniform(0, M_PI);
    const Eigen::Vector3d u(std::cos(yaw), std::sin(yaw), 0);
    const Eigen::Vector3d side = u.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d mid(0.65 + rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), r + rng.uniform(0.025, 0.05));
    perception::Cloud cloud;
    std::vector<std::vector<int>> patches(5);
    // 0: the picked part's seen surface; 1: a piece of it beyond a gap (another patch);
    // 2: a neighbour lying beside it, 12-25 mm from its side; 3: one that moved on its other
    // side, 3-8 mm from its area or 25-40 mm; 4: what the laser saw under its edge, lower down.
    upperSurface(mid, u, r, -0.5 * len, 0.2 * len, 0.002, cloud.xyz, patches[0]);
    upperSurface(mid, u, r, 0.3 * len, 0.5 * len, 0.002, cloud.xyz, patches[1]);
    const double r2 = rng.uniform(0.012, 0.03), gap = rng.uniform(0.012, 0.025);
    const Eigen::Vector3d mid2(mid.x(), mid.y(), r2);
    upperSurface(mid2 + (r + gap + r2) * side, u, r2, -0.3 * len, 0.3 * len, 0.002, cloud.xyz, patches[2]);
    const double gap3 = next_to ? rng.uniform(0.003, 0.008) : rng.uniform(0.025, 0.04);
    const Eigen::Vector3d mid3 = mid - (r + kMargin + gap3 + 0.012) * side + rng.uniform(-0.2, 0.2) * len * u;
    upperSurface(Eigen::Vector3d(mid3.x(), mid3.y(), 0.012), side, 0.012, -0.02, 0.02, 0.002, cloud.xyz, patches[3]);
    for (double t = -0.1 * len; t <= 0.1 * len; t += 0.002)
      for (double c = 0.5 * r; c <= 0.9 * r; c += 0.002) {
        patches[4].push_back(static_cast<int>(cloud.xyz.size()));
        cloud.xyz.push_back((mid + t * u - c * side - (r + 0.015) * Eigen::Vector3d::UnitZ()).cast<float>());
      }
    const perception::Detection picked = lying(mid, u, r, len);
    // The image: changed where the part was (its outline, a little wider) and where the third moved.
    perception::Mask changed{cam.intrinsics().width, cam.intrinsics().height,
                             std::vector<uint8_t>(static_cast<std::size_t>(cam.intrinsics().width) * cam.intrinsics().height, 0)};
    perception::markCapsule(changed, cam, T_B_C, mid - 0.5 * len * u, mid + 0.5 * len * u, r + 0.002);
    perception::markCapsule(changed, cam, T_B_C, Eigen::Vector3d(mid3.x(), mid3.y(), 0.024), Eigen::Vector3d(mid3.x(), mid3.y(), 0.024), 0.018);
    // Both lie where a disc about the part would have taken them (a neighbour touched, a move not seen).
    for (int p : {2, 3})
      for (int i : patches[static_cast<std::size_t>(p)])
        if ((cloud.xyz[static_cast<std::size_t>(i)].cast<double>() - picked.centroid).head<2>().norm() < 0.5 * len + 0.005) {
          ++in_old_disc;
          break;
        }
    const std::vector<uint8_t> alive(cloud.size(), 1);
    const PickedAreaJudgement j =
        judgePickedAreas(changed, cloud, patches, alive, {picked}, cam, T_B_C, 0.0, kMargin, kWith, dc);
    auto has = [](const std::vector<int>& v, int p) { return std::find(v.begin(), v.end(), p) != v.end(); };
    auto goneShare = [&](int p) {
      int n = 0;
      for (int i : patches[static_cast<std::size_t>(p)]) n += j.gone[static_cast<std::size_t>(i)];
      return static_cast<double>(n) / static_cast<double>(patches[static_cast<std::size_t>(p)].size());
    };
    CHECK(goneShare(0) == 1.0);
    CHECK(goneShare(1) == 1.0);
    // With a move beside the area, its changes count as moves (and take the part's points too).
    CHECK(has(next_to ? j.touched_patches : j.with_part_patches, 0));
    CHECK(has(next_to ? j.touched_patches : j.with_part_patches, 1));
    CHECK(goneShare(2) == 0.0);
    CHECK_FALSE(has(j.touched_patches, 2));
    CHECK_FALSE(has(j.with_part_patches, 2));
    CHECK(goneShare(3) > 0.5);
    CHECK(has(j.touched_patches, 3));
    // Under the part's edge: left alone, unless something moved up to the area.
    CHECK(has(j.touched_patches, 4) == next_to);
    CHECK((goneShare(4) > 0.5) == next_to);
    CHECK_FALSE(has(j.with_part_patches, 4));
    // The underside: on the solid's lower half, and over all of its footprint.
    const Solid body = solidOf(picked, 0.0);
    REQUIRE_FALSE(j.under_picked.empty());
    double worst_off = 0, worst_above = -1;
    for (const Eigen::Vector3f& p : j.under_picked) {
      const Eigen::Vector3d w = p.cast<double>() - body.mid;
      const double h = w.dot(body.u);
      worst_off = std::max(worst_off, std::abs((w - h * body.u).norm() - r));
      worst_above = std::max(worst_above, w.z());
      CHECK(std::abs(h) <= 0.5 * len + 1e-6);
    }
    CHECK(worst_off < 1e-5);
    CHECK(worst_above < 1e-5);
    double worst_gap = 0;
    for (int k = 0; k < 50; ++k) {
      const Eigen::Vector3d q = mid + rng.uniform(-0.5, 0.5) * len * u + rng.uniform(-0.95, 0.95) * r * side;
      double best = 1e9;
      for (const Eigen::Vector3f& p : j.under_picked) best = std::min(best, (p.cast<double>() - q).head<2>().norm());
      worst_gap = std::max(worst_gap, best);
    }
    CHECK(worst_gap < 0.005);
  }
  CHECK(in_old_disc > 60);
}

TEST_CASE("A part that lay on a picked one or leaned on it is taken as moved - one beside it or under it is not (seeded)") {
  Rng rng(5151);
  for (int trial = 0; trial < 200; ++trial) {
    CAPTURE(trial);
    const double r = rng.uniform(0.012, 0.04), len = rng.uniform(0.05, 0.2), yaw = rng.uniform(0, M_PI);
    const Eigen::Vector3d u(std::cos(yaw), std::sin(yaw), 0);
    const Eigen::Vector3d side = u.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d mid(0.65, 0.0, r + rng.uniform(0.0, 0.05));
    const perception::Detection picked = lying(mid, u, r, len);
    const double r2 = rng.uniform(0.012, 0.03), len2 = rng.uniform(0.04, 0.15);
    const double yaw2 = rng.uniform(0, M_PI);
    const Eigen::Vector3d u2(std::cos(yaw2), std::sin(yaw2), 0);
    // On it, at 30-80 deg round from its top: touching, its middle higher.
    const double a = deg2rad(rng.uniform(30, 80)) * (rng.uniform() < 0.5 ? -1 : 1);
    const Eigen::Vector3d dir = std::sin(a) * side + std::cos(a) * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d along = rng.uniform(-0.3, 0.3) * len * u;
    const perception::Detection on = lying(mid + along + (r + r2 + rng.uniform(0, 0.004)) * dir, u, r2, len2);
    CHECK(restedOnPicked(on, {picked}, 0.0, 0.01));
    // Beside it on the same floor, along it, 12-30 mm from its side; and under it (it lay on that one).
    const Eigen::Vector3d beside_mid(mid.x(), mid.y(), r2);
    const perception::Detection beside = lying(beside_mid + (r + r2 + rng.uniform(0.012, 0.03)) * side + along, u, r2, len2);
    CHECK_FALSE(restedOnPicked(beside, {picked}, 0.0, 0.01));
    const perception::Detection under = lying(mid + along - (r + r2) * dir, u2, r2, len2);
    CHECK_FALSE(restedOnPicked(under, {picked}, 0.0, 0.01));
    CHECK_FALSE(restedOnPicked(on, {}, 0.0, 0.01));
  }
}

TEST_CASE("A bottle's neck goes out of the bin with its body: the held part's capsule covers a coaxial neck beyond an end, and nothing else (seeded)") {
  Rng rng(3535);
  const BinGeometry bin = testConfig().bin;
  Pose T_B_T = Pose::Identity();
  for (int trial = 0; trial < 200; ++trial) {
    CAPTURE(trial);
    const double r = rng.uniform(0.02, 0.04), len = rng.uniform(0.08, 0.2), yaw = rng.uniform(0, M_PI);
    const Eigen::Vector3d u(std::cos(yaw), std::sin(yaw), rng.uniform(-0.1, 0.1));
    const Eigen::Vector3d e = u.normalized();
    const Eigen::Vector3d mid(0.65, 0.0, r + 0.02);
    perception::Detection body = lying(mid, e, r, len);
    // The neck: thinner, on the axis, past a shoulder of up to a radius beyond one end.
    const double rn = rng.uniform(0.3, 0.6) * r, ln = rng.uniform(0.02, 0.06), shoulder = rng.uniform(0.0, r);
    const double sgn = rng.uniform() < 0.5 ? -1.0 : 1.0;
    const Eigen::Vector3d neck_mid = mid + sgn * (0.5 * len + shoulder + 0.5 * ln) * e;
    const perception::Detection neck = lying(neck_mid, e, rn, ln);
    const perception::Detection held = withNeck(body, neck, 0.75);
    const HeldPart h = heldPart(held, T_B_T, bin, 0.0, 0.05);
    // The capsule reaches over the neck's far end, keeps the body's near end, and its radius.
    const Eigen::Vector3d far = neck_mid + sgn * 0.5 * ln * e, near = mid - sgn * 0.5 * len * e;
    CHECK(segmentDistance(h.a_T, h.b_T, far, far) < 1e-6);
    CHECK(segmentDistance(h.a_T, h.b_T, near, near) < 1e-6);
    CHECK(h.radius == Approx(r));
    // Without the neck the capsule stops short of its far end.
    const HeldPart h0 = heldPart(body, T_B_T, bin, 0.0, 0.05);
    CHECK(segmentDistance(h0.a_T, h0.b_T, far, far) > 0.0);
    // Not a neck: as thick, off the axis, turned away, or far beyond the end.
    const perception::Detection thick = lying(neck_mid, e, 0.9 * r, ln);
    const perception::Detection off = lying(neck_mid + 0.8 * r * e.cross(Eigen::Vector3d::UnitZ()).normalized(), e, rn, ln);
    const Eigen::Vector3d turned_axis = Eigen::AngleAxisd(deg2rad(rng.uniform(15, 90)), Eigen::Vector3d::UnitZ()) * e;
    const perception::Detection turned = lying(neck_mid, turned_axis.normalized(), rn, ln);
    const perception::Detection away = lying(mid + sgn * (0.6 * len + 2.5 * r + 0.5 * ln + 0.01) * e, e, rn, ln);
    for (const perception::Detection* o : {&thick, &off, &turned, &away}) {
      const perception::Detection same = withNeck(body, *o, 0.75);
      CHECK(same.length_m == body.length_m);
      CHECK(same.centroid.isApprox(body.centroid));
    }
  }
}

TEST_CASE("Picked parts that are not a number or run away: the disturbance check's judgement stays bounded and adds nothing not finite (seeded)") {
  const CellConfig cfg = testConfig();
  const CameraModel cam(cfg.camera.intrinsics.k);
  Pose T_B_C = Pose::Identity();
  T_B_C.translation() = Eigen::Vector3d(0.65, 0.0, 0.9);
  T_B_C.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const double odd[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(), -1e300, 1e300, 0.0, -0.02};
  Rng rng(777);
  perception::Cloud cloud;
  std::vector<std::vector<int>> patches(1);
  upperSurface(Eigen::Vector3d(0.65, 0, 0.03), Eigen::Vector3d::UnitX(), 0.03, -0.05, 0.05, 0.004, cloud.xyz, patches[0]);
  const std::vector<uint8_t> alive(cloud.size(), 1);
  const int w = cam.intrinsics().width, h = cam.intrinsics().height;
  for (int trial = 0; trial < 60; ++trial) {
    CAPTURE(trial);
    perception::Detection d = lying(Eigen::Vector3d(0.65, 0, 0.03), Eigen::Vector3d::UnitX(), 0.03, 0.1);
    // One or two fields made odd at a time: radius, length, centroid, axis, normal.
    for (int k = 0; k < 1 + trial % 2; ++k) {
      const double v = odd[static_cast<std::size_t>(rng.uniform(0, 6)) % 6];
      switch (static_cast<int>(rng.uniform(0, 5)) % 5) {
        case 0: d.radius_m = v; break;
        case 1: d.length_m = v; break;
        case 2: d.centroid.x() = v; break;
        case 3: d.axis = Eigen::Vector3d(v, 1, 0); break;
        default: d.approach_normal = Eigen::Vector3d(0, v, 1); break;
      }
    }
    if (trial % 3 == 0) d.kind = perception::DetectionKind::TopFace;
    perception::Mask changed{w, h, std::vector<uint8_t>(static_cast<std::size_t>(w) * h, trial % 2 ? 255 : 0)};
    const PickedAreaJudgement j = judgePickedAreas(changed, cloud, patches, alive, {d}, cam, T_B_C, 0.0, 0.005, 0.004,
                                                   cfg.perception.disturbance);
    CHECK(j.gone.size() == cloud.size());
    CHECK(j.moved.data.size() == changed.data.size());
    CHECK(j.under_picked.size() < 2000000u);  // a 2 m part at 1 mm: the most it may give
    for (const Eigen::Vector3f& p : j.under_picked) REQUIRE(p.allFinite());
    const perception::Detection body = lying(Eigen::Vector3d(0.65, 0, 0.03), Eigen::Vector3d::UnitX(), 0.03, 0.1);
    const perception::Detection held = withNeck(body, d, 0.75);
    CHECK(held.centroid.allFinite());
    CHECK(std::isfinite(held.length_m));
    if (!d.centroid.allFinite()) CHECK_FALSE(restedOnPicked(body, {d}, 0.0, 0.01));
  }
  // Capsules that run far out of the view, start behind the camera or are wider than anything:
  // drawn where they show, in bounded time.
  const auto blank = [&] { return perception::Mask{w, h, std::vector<uint8_t>(static_cast<std::size_t>(w) * h, 0)}; };
  const auto pixelOf = [&](const Eigen::Vector3d& p_B) {
    const auto uv = cam.project(T_B_C.inverse() * p_B);
    REQUIRE(uv);
    return std::pair<int, int>{static_cast<int>(std::lround(uv->x())), static_cast<int>(std::lround(uv->y()))};
  };
  {
    // 2,000 km long and 1 mm thick, across the view: a line over the whole width.
    perception::Mask m = blank();
    perception::markCapsule(m, cam, T_B_C, Eigen::Vector3d(-1e6, 0, 0.05), Eigen::Vector3d(1e6, 0, 0.05), 0.001);
    const int v = pixelOf(Eigen::Vector3d(0.65, 0, 0.05)).second;
    for (int u : {3, w / 4, w / 2, w - 4}) {
      CAPTURE(u);
      CHECK(m.at(u, v));
    }
    CHECK(m.count() < static_cast<std::size_t>(w) * h / 50);
  }
  {
    // From behind the camera down into the bin: the part in front of it is drawn.
    perception::Mask m = blank();
    const Eigen::Vector3d end(0.95, 0.05, 0.05);
    perception::markCapsule(m, cam, T_B_C, Eigen::Vector3d(-0.35, -0.2, 1.5), end, 0.003);
    const auto [u, v] = pixelOf(end);
    CHECK(m.at(u, v));
  }
  {
    // A ball wider than the world at the middle of the view covers the whole image.
    perception::Mask m = blank();
    perception::markCapsule(m, cam, T_B_C, Eigen::Vector3d(0.65, 0, 0.05), Eigen::Vector3d(0.65, 0, 0.05), 1e300);
    CHECK(m.count() == static_cast<std::size_t>(w) * h);
  }
}

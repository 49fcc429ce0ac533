// Integration tests of the controller over the simulated cell: real loopback RSI between the
// endpoint and the simulated robot controller, mock sensors with fault injection.
#include <catch2/catch.hpp>
#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "common/rng.h"
#include "controller/approachability.h"
#include "perception/patch.h"
#include "controller/cell_controller.h"
#include "controller/reachability.h"
#include "controller/config_loader.h"
#include "controller/control_socket.h"
#include "controller/sim_rig.h"
#include "controller/transit.h"

using namespace cell;

namespace {
const std::string kConfig = BINCELL_SOURCE_DIR "/tests/data/cell_test.yaml";

CellConfig testConfig(std::vector<std::string> sets = {}) {
  const std::string journal = "/tmp/bincell_cell_" + std::to_string(::getpid()) + "_" +
                              std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()) + ".jsonl";
  sets.push_back("controller.journal=" + journal);
  return loadConfig(kConfig, sets);
}

struct Result {
  State state;
  CellStats stats;
  int remaining;
  SimRigCounters rig;
  uint64_t journal_lines;
  bool robot_link_after;
  double cell_s = 0;  ///< how long the run took on the cell's clock (virtual in lockstep)
  /// The largest turn of an axis between two cycles of the arm's path over the run, the joints
  /// followed cycle by cycle from the reference branch (infinity: a pose with no solution). A
  /// real arm keeps its configuration in a Cartesian correction: a jump is a move it cannot make.
  double worst_joint_step_deg = 0;
};

double worstJointStep(SimRig& rig, const CellConfig& cfg, int64_t t0, int64_t t1) {
  const rsi::Kinematics kin(cfg.rsi.kinematics);
  rsi::Joints q{};
  if (kin.inverse(rig.robot().flangeAt(t0), cfg.rsi.kinematics.reference_deg, q) != rsi::IkStatus::Ok)
    return std::numeric_limits<double>::infinity();
  double worst = 0;
  const int64_t step = static_cast<int64_t>(cfg.rsi.cycle_ms * 1e6);
  for (int64_t t = t0 + step; t <= t1; t += step) {
    rsi::Joints next{};
    if (kin.inverse(rig.robot().flangeAt(t), q, next) != rsi::IkStatus::Ok) return std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < 6; ++i) worst = std::max(worst, std::abs(next[i] - q[i]));
    q = next;
  }
  return worst;
}

Result runCell(const CellConfig& cfg, const std::function<void(SimRig&, CellController&, std::atomic<bool>&)>& during = {}) {
  SimRig rig(cfg);
  rig.start(cfg.sim.seed);
  Journal journal(cfg.controller.journal);
  CellController ctl(cfg, rig.devices(), journal);
  std::atomic<bool> stop{false};
  std::thread side;
  if (during) side = std::thread([&] { during(rig, ctl, stop); });
  const int64_t t0 = rig.clock().nowNs();
  const State s = ctl.run(stop);
  const double cell_s = static_cast<double>(rig.clock().nowNs() - t0) * 1e-9;
  if (side.joinable()) side.join();
  Result r{s, ctl.stats(), 0, rig.counters(), journal.counters().lines, rig.endpoint().state().link_up, cell_s};
  if (cfg.sim.lockstep) r.worst_joint_step_deg = worstJointStep(rig, cfg, t0, rig.clock().nowNs());
  std::lock_guard lock(rig.cell().mutex());
  r.remaining = rig.cell().world().presentCount();
  return r;
}

/// The pick records of a journal (bin headers and event lines left out).
std::vector<nlohmann::json> pickRecords(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    nlohmann::json j = nlohmann::json::parse(line);
    if (!j.contains("segment") && !j.contains("event")) out.push_back(std::move(j));
  }
  return out;
}
}  // namespace

TEST_CASE("A full bin is emptied over the real RSI path - every pick is journaled") {
  const CellConfig cfg = testConfig();
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.stats.picked == 4);
  CHECK(r.stats.bin_empty_seen);
  CHECK(r.rig.wall_collisions == 0);
  CHECK(r.rig.transit_collisions == 0);
  const auto lines = pickRecords(cfg.controller.journal);
  REQUIRE(lines.size() == r.journal_lines);
  int ok = 0;
  for (const auto& j : lines) ok += j["success"].get<bool>() ? 1 : 0;
  CHECK(ok == 4);
}

TEST_CASE("Lockstep: a bin run twice - once beside a busy thread - takes the same simulated time to the cycle") {
  // What a lockstep run does and how long it takes in simulated time may not depend on how the
  // machine ran its threads: the time to the end state, the picks and the scans agree exactly.
  auto once = [](bool busy) {
    const CellConfig cfg = testConfig({"sim.lockstep=true", "sim.objects=6", "sim.mix=mixed", "sim.seed=5"});
    std::atomic<bool> done{false};
    std::thread load;
    if (busy)  // bounded: ends with the run, or after 60 s whatever happens
      load = std::thread([&] {
        const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
        volatile double x = 1;
        while (!done.load() && std::chrono::steady_clock::now() < until)
          for (int i = 0; i < 100000; ++i) x = x * 1.0000001 + 1e-9;
      });
    const Result r = runCell(cfg);
    done.store(true);
    if (load.joinable()) load.join();
    return r;
  };
  const Result a = once(false), b = once(true);
  REQUIRE(a.state == State::Done);
  CHECK(b.state == State::Done);
  CHECK(a.stats.run_s > 5);
  CHECK(a.stats.run_s == b.stats.run_s);  // exactly: whole cycles of the same clock
  CHECK(a.stats.picked == b.stats.picked);
  CHECK(a.stats.pick_attempts == b.stats.pick_attempts);
  CHECK(a.stats.scans == b.stats.scans);
  CHECK(a.stats.time.floor_s == b.stats.time.floor_s);
}

TEST_CASE("Standing bottles and cans are carried over the rim: no part or rod touches a wall on the way") {
  // Tall standing objects hang far below the cup: the way to the place lifts until they clear.
  const CellConfig cfg = testConfig({"sim.mix=general", "sim.objects=5", "sim.standing_fraction=0.6", "sim.seed=3"});
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.stats.picked >= 4);
  CHECK(r.rig.transit_collisions == 0);
  CHECK(r.rig.wall_collisions == 0);
  // The ways in and out went through their vias (the simulated arm followed the blended paths
  // the endpoint built, and the world watched every cycle of them).
  CHECK(r.stats.blended_motions >= r.stats.picked);
}

namespace {
// The shipped simulated cell in lockstep on a mixed bin of 20 (seed as text), with a journal of
// its own that is removed after.
Result runShippedBin(const std::string& seed) {
  const std::string journal = "/tmp/bincell_cell_bin_" + std::to_string(::getpid()) + "_" + seed + ".jsonl";
  const CellConfig cfg = loadConfig(BINCELL_SOURCE_DIR "/config/sim.yaml",
                                    {"sim.lockstep=true", "sim.objects=20", "sim.mix=mixed", "sim.seed=" + seed,
                                     "controller.journal=" + journal, "controller.control_socket=", "logging.level=warn"});
  Result r = runCell(cfg);
  std::remove(journal.c_str());
  return r;
}

// A bin emptied without a fault on the way: nothing left, no rod into an object or a wall, no
// part into a wall on the way out.
void checkEmptiedCleanly(const Result& r) {
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.rig.object_collisions == 0);
  CHECK(r.rig.transit_collisions == 0);
  CHECK(r.rig.wall_collisions == 0);
}
}  // namespace

TEST_CASE("Objects moved by earlier picks are not run into: seeded mixed bins of 20 without a rod touching an object at a grasp") {
  // Bins where, with looks put off while far-away picks go on, neighbours pushed by a pick lay
  // where a later rod went: the shipped simulated cell, lockstep. Seeds 9 and 49: with a picked
  // part's area judged in 3D, a tube that rolled into the area of a can just picked, and a
  // pellet that dropped when the pellet it leaned on was picked (neither seen as a move by the
  // image alone) were run into, or grasped where they had been.
  for (const char* seed : {"21", "32", "36", "9", "49"}) {
    CAPTURE(seed);
    const Result r = runShippedBin(seed);
    checkEmptiedCleanly(r);
    CHECK(r.stats.pick_attempts == r.stats.picked);
  }
}

TEST_CASE("Points the fits add to the cloud (an open tube's ring) have their flags at the disturbance check: a seeded mixed bin of 20 is emptied") {
  // Seed 26: open tubes' rings add points to the fitted cloud, and looks follow; the flags
  // sized before the fits were written past their end (a crash a few picks later).
  const Result r = runShippedBin("26");
  CHECK(r.stats.fault.empty());
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
}

TEST_CASE("Seeded mixed bins 19 and 47: no motion crawls - each within 2.5 times its floor, and the arm's path one a real arm can follow") {
  // Picks near the robot's base, where the wrist is close to its singularity: the joints of a
  // motion's start were solved afresh from the reference, and came out on the other wrist
  // branch than the one the arm had taken on its way there. On that branch the way to the place
  // ran A6 into its limit and jumped to the other (half a turn of A4 and A6 in one step), and the
  // motion was capped for that jump: 9.3 s on a floor of 1.5 s. The joints are now followed from
  // one motion to the next, and a jump of the wrist counts as a change of branch.
  for (const char* seed : {"19", "47"}) {
    CAPTURE(seed);
    const Result r = runShippedBin(seed);
    checkEmptiedCleanly(r);
    // A straight motion near the base is slowed to its wrist's speed limit, which the Cartesian
    // floor leaves out: seed 47's way from the view pose to a part near the base is 2.0 times
    // its floor (the branch jump made it 5.7).
    CHECK(r.stats.worst_motion_vs_floor > 1.0);
    CHECK(r.stats.worst_motion_vs_floor < 2.5);
    CHECK(r.worst_joint_step_deg < 5.0);  // a cycle at the fastest axis's speed is 2.9 deg
  }
}

TEST_CASE("The motion floor is below every run of the simulated robot, which keeps the limits") {
  const CellConfig cfg = testConfig();
  const Result r = runCell(cfg);
  REQUIRE(r.state == State::Done);
  const TimeBook& t = r.stats.time;
  CHECK(t.floor_s > 0);
  const double run_s = t.scans_s + t.perception_s + t.planning_s + t.camera_s + t.pick_place_s + t.other_s;
  CHECK(t.floor_s < run_s);
  CHECK(t.motion_s > 0);
}

TEST_CASE("Axis-correction mode: the bin is emptied with AK joint corrections") {
  const CellConfig cfg = testConfig({"rsi.mode=axis"});
  REQUIRE(cfg.rsi.correctionTag() == "AK");
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.stats.picked == 4);
  CHECK(r.rig.wall_collisions == 0);
  CHECK(r.stats.fault.empty());
}

TEST_CASE("A scan with nothing pickable is followed by a sweep from the other side before stopping") {
  // A rod as wide as the bin: every candidate's approach hits a wall, from either side.
  const CellConfig cfg = testConfig({"gripper.rod_radius_m=0.19", "controller.max_scans_without_pick=2"});
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.stats.picked == 0);
  CHECK(r.remaining == 4);
  CHECK_FALSE(r.stats.bin_empty_seen);
  CHECK(r.stats.skipped_unreachable > 0);
  CHECK(r.stats.scans == 2);
  CHECK(r.stats.complementary_scans == 1);  // the second look came from the other side
  CHECK(r.rig.wall_collisions == 0);
}

TEST_CASE("Fixed poses out of the arm's reach fault before any motion - with the reason") {
  // The robot moved 1.4 m back: nothing in the bin can be reached, and neither can the view.
  // The config loader refuses it (--check-config says so before anything runs) ...
  try {
    testConfig({"rsi.kinematics.base_in_root.xyz_m=[1.4, 0, -0.2]"});
    FAIL("the loader accepted fixed poses out of reach");
  } catch (const ConfigError& e) {
    CHECK_THAT(e.what(), Catch::Contains("camera.view_pose") && Catch::Contains("cannot be reached"));
  }
  // ... and the controller checks again before moving (a config built in code, or a kinematics
  // that differs from the one the loader saw).
  CellConfig far = testConfig();
  far.rsi.kinematics.base_in_root.xyz_m = {1.4, 0, -0.2};
  const Result r = runCell(far);
  CHECK(r.state == State::Fault);
  CHECK(r.stats.fault.find("out of the arm's reach") != std::string::npos);
  CHECK(r.stats.picked == 0);
  CHECK(r.stats.pick_attempts == 0);
}

namespace {

// A lying cylinder on the floor as a detection (contact on top) and the points a scan from
// above sees of it: its upper half, with noise.
struct LyingTarget {
  perception::Detection det;
  std::vector<Eigen::Vector3f> points;
};
LyingTarget lyingTarget(Rng& rng, const Eigen::Vector2d& at) {
  LyingTarget t;
  const double R = rng.uniform(0.010, 0.030), len = rng.uniform(0.04, 0.2), phi = rng.uniform(0, 2 * M_PI);
  const Eigen::Vector3d axis(std::cos(phi), std::sin(phi), 0), up(0, 0, 1), side = up.cross(axis);
  const Eigen::Vector3d centre(at.x(), at.y(), R);
  for (int i = 0; i < 1500; ++i) {
    const double a = rng.uniform(-1.4, 1.4), u = rng.uniform(-len / 2, len / 2);
    const Eigen::Vector3d p = centre + u * axis + R * (std::cos(a) * up + std::sin(a) * side);
    t.points.push_back((p + Eigen::Vector3d(rng.normal(0, 3e-4), rng.normal(0, 3e-4), rng.normal(0, 3e-4))).cast<float>());
  }
  // The fit is a little off: half a millimetre and half a degree.
  t.det.kind = perception::DetectionKind::Cylinder;
  t.det.radius_m = R + rng.uniform(-5e-4, 5e-4);
  t.det.axis = Eigen::AngleAxisd(deg2rad(rng.uniform(-0.5, 0.5)), up) * axis;
  t.det.approach_normal = up;
  t.det.centroid = centre + Eigen::Vector3d(rng.uniform(-5e-4, 5e-4), rng.uniform(-5e-4, 5e-4), R + rng.uniform(-5e-4, 5e-4));
  t.det.length_m = len;
  return t;
}

// The grasp pose on the target with the approach turned `tilt` about its axis.
Pose tiltedGrasp(const perception::Detection& d, double tilt_deg) {
  const Eigen::Vector3d n = Eigen::AngleAxisd(deg2rad(tilt_deg), d.axis.normalized()) * d.approach_normal;
  const Eigen::Vector3d axis_pt = d.centroid - d.radius_m * d.approach_normal;
  return perception::approachPose(axis_pt + d.radius_m * n, n, d.axis);
}

// Distance from a rod (cup at T's origin, back along -z, length L) to a solid standing
// cylinder of radius R from the floor up to height H at c (xy).
double rodToStanding(const Pose& T, double L, const Eigen::Vector2d& c, double R, double H) {
  double best = 1e9;
  for (double s = 0; s <= L; s += 0.0005) {
    const Eigen::Vector3d p = T.translation() - s * T.linear().col(2);
    const double radial = std::max(0.0, (p.head<2>() - c).norm() - R);
    const double over = std::max(0.0, p.z() - H);
    best = std::min(best, std::hypot(radial, over));
  }
  return best;
}

// Distance from a rod (cup at T's origin, back along -z, length L) to a solid cylinder of
// radius R and length len about `axis` through `centre`.
double rodToLying(const Pose& T, double L, const Eigen::Vector3d& centre, const Eigen::Vector3d& axis, double R, double len) {
  double best = 1e9;
  for (double s = 0; s <= L; s += 0.0005) {
    const Eigen::Vector3d w = T.translation() - s * T.linear().col(2) - centre;
    const double h = w.dot(axis);
    const double radial = std::max(0.0, (w - h * axis).norm() - R);
    const double along = std::max(0.0, std::abs(h) - len / 2);
    best = std::min(best, std::hypot(radial, along));
  }
  return best;
}

}  // namespace

TEST_CASE("The rod keeps clear of a lying neighbour's fitted body once its points are gone (seen to move), and not of the target's own pieces (seeded)") {
  // Seed 35: the cup went down beside a large can lying higher than the target. The camera had
  // seen the can move a little (a pick beside it), and its points were taken out of the rod
  // check; the can itself, a few millimetres from where it was, met the cup 2 mm from its side.
  // What is left of it is its fit: the whole can, where the scan saw it.
  const CellConfig cfg = testConfig();
  const double L = cfg.gripper.rod_length_m, sim_clear = 0.8 * cfg.gripper.rod_radius_m;
  const double margin = cfg.gripper.rod_radius_m + cfg.gripper.clearance_m;
  Rng rng(3535);
  int truth_hits = 0, clear_far = 0;
  for (int k = 0; k < 400; ++k) {
    CAPTURE(k);
    const Eigen::Vector2d at(0.65 + rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05));
    const LyingTarget t = lyingTarget(rng, at);
    const Pose T = tiltedGrasp(t.det, rng.uniform(-45, 45));
    if (rodCollision(T, cfg.bin, cfg.gripper, {}) == RodHit::Wall) continue;
    // A lying neighbour beside it, up to 6 cm higher (on the pile), its top 55 deg each way seen.
    const double dir = rng.uniform(0, 2 * M_PI), off = rng.uniform(0.0, 0.09);
    const Eigen::Vector2d c2 = at + off * Eigen::Vector2d(std::cos(dir), std::sin(dir));
    LyingTarget n = lyingTarget(rng, c2);
    const double lift = rng.uniform(0.0, 0.06);
    const Eigen::Vector3d up(0, 0, 1), axis = n.det.axis.normalized();
    const Eigen::Vector3d centre(c2.x(), c2.y(), n.det.radius_m + lift);
    n.det.centroid.z() += lift;
    n.det.graspable = true;
    n.det.patch = 7;
    // Solid objects do not overlap.
    const Eigen::Vector3d t_mid = t.det.centroid - t.det.radius_m * t.det.approach_normal;
    const Eigen::Vector3d tu = t.det.axis.normalized() * (0.5 * t.det.length_m), nu = axis * (0.5 * n.det.length_m);
    if (segmentDistance(t_mid - tu, t_mid + tu, centre - nu, centre + nu) < t.det.radius_m + n.det.radius_m + 0.001) continue;
    perception::Detection target = t.det;
    target.graspable = true;
    target.patch = 3;
    const auto bodies = bodiesBeside(target, {&target, &n.det});
    REQUIRE(bodies.size() == 1);
    const double floor_z = cfg.bin.T_B_bin.pose().translation().z();
    const bool body_hit = rodMeetsBody(T, cfg.gripper, *bodies[0], floor_z);
    const double truth = rodToLying(T, L, centre, axis, n.det.radius_m, n.det.length_m);
    if (truth < sim_clear) {
      ++truth_hits;
      CHECK(body_hit);  // every grasp the simulated cell would refuse
    } else if (truth > margin + 0.002) {
      ++clear_far;
      CHECK_FALSE(body_hit);  // and none the fit's error cannot explain
    }
  }
  CHECK(truth_hits > 40);
  CHECK(clear_far > 60);
  // The target's own pieces and poor fits are no bodies; a standing object is one down to the floor.
  perception::Detection t = lyingTarget(rng, {0.6, 0.0}).det;
  t.graspable = true;
  t.patch = 1;
  perception::Detection piece = t, poor = t, standing;
  piece.patch = 2;
  piece.centroid += 0.08 * t.axis.normalized();
  piece.radius_m *= 1.1;
  poor.patch = 4;
  poor.centroid += Eigen::Vector3d(0.0, 0.05, 0.0);
  poor.axis = Eigen::Vector3d(0, 1, 0);
  poor.graspable = false;
  standing.kind = perception::DetectionKind::TopFace;
  standing.graspable = true;
  standing.patch = 5;
  standing.radius_m = 0.02;
  standing.centroid = t.centroid + Eigen::Vector3d(0.0, 0.0, 0.15);
  standing.centroid.head<2>() += Eigen::Vector2d(0.03, 0.0).eval();  // its side 10 mm from the rod
  const auto kept = bodiesBeside(t, {&t, &piece, &poor, &standing});
  REQUIRE(kept.size() == 1);
  CHECK(kept[0] == &standing);
  const Pose down = tiltedGrasp(t, 0.0);
  CHECK(rodMeetsBody(down, cfg.gripper, standing, 0.0));  // its body beside the cup, below its top
  standing.centroid.head<2>() += Eigen::Vector2d(0.03, 0.0).eval();
  CHECK_FALSE(rodMeetsBody(down, cfg.gripper, standing, 0.0));
}

TEST_CASE("The rod check finds a standing neighbour's side beside the cup from its top face alone, and the target's own surface never refuses (seeded)") {
  // The scan sees a standing object's top, not its side: a rod that goes under the top
  // within its radius meets the side. The simulated cell refuses a grasp whose rod comes
  // closer than 0.8 rod radii to another object; every such pose must be refused here.
  const CellConfig cfg = testConfig();
  const double L = cfg.gripper.rod_length_m, sim_clear = 0.8 * cfg.gripper.rod_radius_m;
  Rng rng(4242);
  int truth_hits = 0, old_misses = 0, free_ok = 0, walls = 0;
  for (int k = 0; k < 400; ++k) {
    CAPTURE(k);
    const Eigen::Vector2d at(0.65 + rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05));
    LyingTarget t = lyingTarget(rng, at);
    const Pose T = tiltedGrasp(t.det, rng.uniform(-45, 45));
    if (rodCollision(T, cfg.bin, cfg.gripper, {}) == RodHit::Wall) {
      ++walls;
      continue;  // the walls are checked first, by their own test
    }
    // Alone on the floor: its own points never refuse it.
    std::vector<Eigen::Vector3f> pts = t.points;
    for (int i = 0; i < 400; ++i)
      pts.emplace_back(static_cast<float>(at.x() + rng.uniform(-0.15, 0.15)), static_cast<float>(at.y() + rng.uniform(-0.15, 0.15)), 0.f);
    const RodHit alone = rodCollision(T, cfg.bin, cfg.gripper, pts, 0.012, &t.det);
    CHECK(alone == RodHit::None);
    if (alone == RodHit::None) ++free_ok;
    // A standing neighbour, taller than the target, of which only the top disc is seen.
    const double Rn = rng.uniform(0.010, 0.040), H = 2 * t.det.radius_m + rng.uniform(0.003, 0.2);
    const double dir = rng.uniform(0, 2 * M_PI), off = rng.uniform(0.0, 0.07) + Rn;
    const Eigen::Vector2d c = at + off * Eigen::Vector2d(std::cos(dir), std::sin(dir));
    std::vector<Eigen::Vector3f> with = pts;
    for (double x = -Rn; x <= Rn; x += 0.002)
      for (double y = -Rn; y <= Rn; y += 0.002)
        if (x * x + y * y <= Rn * Rn) with.emplace_back(static_cast<float>(c.x() + x), static_cast<float>(c.y() + y), static_cast<float>(H));
    if (rodToStanding(T, L, c, Rn, H) >= sim_clear) continue;
    ++truth_hits;
    CHECK(rodCollision(T, cfg.bin, cfg.gripper, with, 0.012, &t.det) == RodHit::Object);
    if (rodCollision(T, cfg.bin, cfg.gripper, with) == RodHit::None) ++old_misses;  // the cloud alone, no target
  }
  CHECK(free_ok + walls == 400);
  CHECK(walls < 100);
  CHECK(truth_hits > 50);
  CHECK(old_misses > 10);  // what the points inside the rod alone did not see
}

TEST_CASE("Seeded mixed bins 10, 12 and 31: every grasp holds, and no part touches a wall on its way out") {
  // Seed 10: a rod went down beside a standing pellet whose side the scan did not see (3
  // refused grasps). Seed 12: a long tube leant on a standing bottle; the bottle was picked
  // and the tube, whose seen part ended short of the bottle's body, was picked where it had
  // been (3 grasps at nothing). Seed 31: a part 138 mm long of which 52 mm were seen (the rest
  // lay under a part picked before) was drawn out of the pile along a tilted approach into a
  // wall (with the part taken as long as seen).
  for (const char* seed : {"10", "12", "31"}) {
    CAPTURE(seed);
    const Result r = runShippedBin(seed);
    checkEmptiedCleanly(r);
    CHECK(r.rig.grasps_failed == 0);
  }
}

TEST_CASE("The approach search accepts only reachable tilts and says when reach alone failed") {
  perception::Detection d;
  d.kind = perception::DetectionKind::TopFace;
  d.centroid = {0.65, 0.0, 0.05};
  d.approach_normal = {0, 0, 1};  // the outward surface normal
  d.axis = {0, 0, 1};
  d.radius_m = 0.02;
  const CellConfig cfg = testConfig();
  RodHit why = RodHit::None;
  // Nothing reachable: no approach, and the reason is reach, not a collision.
  auto a = findApproach(d, cfg.bin, cfg.gripper, cfg.controller, {}, &why, [](const Pose&) { return false; });
  CHECK_FALSE(a.has_value());
  CHECK(why == RodHit::Unreachable);
  // Only tilted approaches are reachable (a wrist singularity straight down): the smallest
  // reachable tilt is chosen.
  a = findApproach(d, cfg.bin, cfg.gripper, cfg.controller, {}, &why, [](const Pose& T) { return std::abs(T.linear().col(2).z()) < 0.999; });
  REQUIRE(a.has_value());
  CHECK(a->tilt_deg == Approx(cfg.controller.tilt_step_deg));
  // The reach check itself names the failing waypoint and the joint problem.
  const rsi::Kinematics k(cfg.rsi.kinematics);
  rsi::Joints q0{};
  const Pose home = poseFromKuka({650, 0, 900, 0, 0, 180});
  REQUIRE(k.inverse(home, cfg.rsi.kinematics.reference_deg, q0) == rsi::IkStatus::Ok);
  const ReachCheck ok = checkReach(k, home, q0, {poseFromKuka({700, 100, 500, 0, 0, 180})});
  CHECK(ok.ok);
  const ReachCheck bad = checkReach(k, home, q0, {poseFromKuka({700, 100, 500, 0, 0, 180}), poseFromKuka({2600, 0, 500, 0, 0, 180})});
  CHECK_FALSE(bad.ok);
  CHECK(bad.waypoint == 1);
  CHECK(bad.reason().find("out_of_reach at waypoint 2") != std::string::npos);
}

TEST_CASE("Disturbed neighbours are detected and skipped without a re-scan") {
  // A denser pile where lifting an object moves its neighbours.
  const CellConfig cfg = testConfig({"sim.objects=10", "sim.nudge_probability=1.0", "sim.seed=11"});
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.rig.nudged > 0);
  CHECK(r.stats.disturbances_detected > 0);
  CHECK(r.stats.picked == 10);
  CHECK(r.stats.scans < r.stats.picked);  // several picks per scan: the image diff replaced re-scans
}

TEST_CASE("A failed pick is retried inside its uncertainty and then succeeds") {
  // The real cup sits 9.5 mm behind its calibration: the first press (2 mm) stops 7.5 mm
  // short of the surface, beyond the 6 mm grasp tolerance; the deeper retry reaches it.
  // A miss this large is a known systematic error, outside any estimate's ellipsoid: fixed steps.
  const CellConfig cfg = testConfig({"sim.tool_offset_error_m=[0, 0, -0.0095]", "controller.retry_offset_m=0.003",
                                     "controller.retry_mode=fixed"});
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.stats.failed_picks >= 1);
  CHECK(r.stats.picks_with_retry >= 1);
  CHECK(r.stats.pick_attempts > r.stats.picked);
}

TEST_CASE("Failed picks walk the correction grid inside the confidence ellipsoid and succeed") {
  // 8.5 mm short: the first press stops 6.5 mm off the surface (tolerance 6 mm); one grid step
  // (0.75 mm) into the surface, inside the ellipsoid, holds.
  const CellConfig cfg = testConfig({"sim.tool_offset_error_m=[0, 0, -0.0085]", "controller.max_retries=16", "sim.objects=2"});
  REQUIRE(cfg.controller.retry_mode == RetryMode::Grid);
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.stats.picks_with_retry >= 1);
  int with_grid = 0;
  for (const auto& j : pickRecords(cfg.controller.journal)) {
    if (!j["success"].get<bool>()) continue;
    REQUIRE(j["uncertainty"].is_object());
    CHECK(j["uncertainty"]["level"] == 0.95);
    CHECK(j["uncertainty"]["semi_axes_mm"][0].get<double>() >= j["uncertainty"]["semi_axes_mm"][2].get<double>());
    if (j["attempts"].get<int>() < 2) continue;
    ++with_grid;
    // The correction that held lies inside the ellipsoid and goes into the surface.
    const auto& o = j["success_offset_m"];
    const Eigen::Vector3d off(o[0].get<double>(), o[1].get<double>(), o[2].get<double>());
    const auto& n = j["approach_normal"];
    CHECK(off.dot(Eigen::Vector3d(n[0].get<double>(), n[1].get<double>(), n[2].get<double>())) < 0);  // against the outward normal
    CHECK(off.norm() * 1e3 <= j["uncertainty"]["semi_axes_mm"][0].get<double>() + 1e-6);
  }
  CHECK(with_grid >= 1);
}

TEST_CASE("Robot link lost mid-pick: hold and a clean stop / the journal intact") {
  const CellConfig cfg = testConfig();
  const Result r = runCell(cfg, [](SimRig& rig, CellController& ctl, std::atomic<bool>&) {
    while (ctl.state() != State::Pick && ctl.state() != State::Fault && ctl.state() != State::Done)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    rig.robot().silenceFor(3'600'000);  // the robot goes silent (in simulated time: lockstep)
  });
  CHECK(r.state == State::Fault);
  CHECK_THAT(r.stats.fault, Catch::Contains("link lost"));
  CHECK_FALSE(r.robot_link_after);
  for (const auto& j : pickRecords(cfg.controller.journal)) CHECK(j.contains("success"));
}

TEST_CASE("A robot silent for longer than the link timeout mid-motion is a lost link even when it comes back") {
  // The endpoint drops the trajectory and starts a new session when the robot returns; the
  // controller must see that at once, not wait for the motion timeout.
  // The silence (50 ms) outlasts the link timeout (20 ms) but ends before a controller waiting
  // for virtual time that stopped looks again (100 ms of real time), so the controller usually
  // finds the link up again, in a new session. The old check then waited for the motion timeout
  // (an hour of virtual time here: minutes of real time).
  CellConfig cfg = testConfig({"rsi.link_timeout_ms=20"});
  cfg.controller.motion_timeout_s = 3600;
  const Result r = runCell(cfg, [&](SimRig& rig, CellController& ctl, std::atomic<bool>&) {
    while (ctl.state() != State::Pick && ctl.state() != State::Fault && ctl.state() != State::Done)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    rig.robot().silenceFor(50);
  });
  CHECK(r.state == State::Fault);
  CHECK_THAT(r.stats.fault, Catch::Contains("link lost"));
  // The link rule ended it, not the motion timeout: on the cell's clock the run is far shorter.
  CHECK(r.cell_s < cfg.controller.motion_timeout_s / 2);
  for (const auto& j : pickRecords(cfg.controller.journal)) CHECK(j.contains("success"));
}

TEST_CASE("Camera timeouts fall back to re-scans - the bin is still emptied") {
  const CellConfig cfg = testConfig({"sim.camera_faults.timeout_probability=1.0", "camera.timeout_ms=20"});
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.stats.camera_failures > 0);
  // Without an image every pick after the first follows a re-scan, unless nothing picked since
  // the last look was near it.
  CHECK(r.stats.rescans + r.stats.isolated_picks >= r.stats.picked);
  CHECK(r.stats.rescans >= 1);
}

TEST_CASE("Scanner profile loss rejects the scan and re-scans") {
  // One disconnect during the first sweep, then the sensor is back.
  const CellConfig cfg = testConfig({"sim.scanner_faults.disconnect_after=200", "sim.scanner_faults.reconnect_after_ms=100"});
  const Result r = runCell(cfg);
  CHECK(r.state == State::Done);
  CHECK(r.remaining == 0);
  CHECK(r.stats.scan_failures >= 1);
  CHECK(r.stats.rescans >= 1);
}

TEST_CASE("A stop request mid-motion holds and stops cleanly - during a pick and during the scan sweep") {
  const State during = GENERATE(State::Pick, State::Scan);
  CAPTURE(static_cast<int>(during));
  const CellConfig cfg = testConfig();
  const Result r = runCell(cfg, [during](SimRig&, CellController& ctl, std::atomic<bool>& stop) {
    while (ctl.state() != during && ctl.state() != State::Done) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    stop.store(true);
  });
  CHECK(r.state == State::Fault);
  CHECK_THAT(r.stats.fault, Catch::Contains("stop"));
  CHECK(r.stats.picked == 0);  // nothing journaled as a pick
  // The fault names the stop, not "motion timed out": the sweep did not run to its end first.
}

TEST_CASE("The transition table allows the documented cycle and nothing else") {
  CHECK(transitionAllowed(State::Init, State::WaitRobot));
  CHECK(transitionAllowed(State::DisturbanceCheck, State::Check));
  CHECK(transitionAllowed(State::DisturbanceCheck, State::Scan));
  CHECK(transitionAllowed(State::Segment, State::Done));
  CHECK(transitionAllowed(State::Pick, State::Fault));
  CHECK_FALSE(transitionAllowed(State::Init, State::Pick));
  CHECK_FALSE(transitionAllowed(State::Done, State::Scan));
  CHECK_FALSE(transitionAllowed(State::Place, State::Scan));
}

// ---- the daemon as a process ----

namespace {
pid_t spawn(const std::vector<std::string>& args, const std::vector<std::string>& env = {}) {
  const pid_t pid = fork();
  if (pid == 0) {
    for (const auto& e : env) putenv(const_cast<char*>(e.c_str()));
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const int devnull = ::open("/dev/null", 1);
    dup2(devnull, 2);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}
int waitExit(pid_t pid, int timeout_s) {
  for (int i = 0; i < timeout_s * 100; ++i) {
    int st = 0;
    if (waitpid(pid, &st, WNOHANG) == pid) return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}
/// Complete pick records on disk (a torn last line is not one).
std::size_t countLines(const std::string& path) {
  std::ifstream in(path);
  std::size_t n = 0;
  for (std::string l; std::getline(in, l);) {
    if (l.empty()) continue;
    try {
      const auto j = nlohmann::json::parse(l);
      n += j.contains("segment") || j.contains("event") ? 0 : 1;
    } catch (const std::exception&) {
    }
  }
  return n;
}
const std::string kDaemon = std::string(BINCELL_BIN_DIR) + "/cell-controller";
}  // namespace

TEST_CASE("kill -9 mid-run / then a restart resumes from the journal with no completed pick lost") {
  const std::string journal = "/tmp/bincell_kill9_" + std::to_string(::getpid()) + ".jsonl";
  std::remove(journal.c_str());
  const pid_t pid = spawn({kDaemon, "--config", kConfig, "--set", "controller.journal=" + journal, "--set", "sim.objects=6"});
  // Kill it hard as soon as two picks are on disk.
  for (int i = 0; i < 3000 && countLines(journal) < 2; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  const std::size_t before = countLines(journal);
  REQUIRE(before >= 2);
  std::vector<std::string> first;
  {
    std::ifstream in(journal);
    for (std::string l; std::getline(in, l);) first.push_back(l);
  }
  for (const auto& l : first)
    if (!l.empty()) CHECK_NOTHROW(nlohmann::json::parse(l));
  // Restart: the old lines stay as they were. The simulated cell's restart is a full bin
  // again, so it is a new segment of the journal whose picks are numbered from 1, and the
  // summary agrees with it.
  const std::string summary = journal + ".summary.json";
  const pid_t again = spawn({kDaemon, "--config", kConfig, "--set", "controller.journal=" + journal, "--set", "sim.objects=3",
                             "--summary", summary});
  CHECK(waitExit(again, 120) == 0);
  std::ifstream in(journal);
  std::vector<std::string> all;
  for (std::string l; std::getline(in, l);) all.push_back(l);
  REQUIRE(all.size() >= first.size());
  for (std::size_t i = 0; i < first.size(); ++i) CHECK(all[i] == first[i]);
  CHECK(countLines(journal) > before);
  int headers = 0, last_pick = 0;
  for (std::size_t i = first.size(); i < all.size(); ++i) {
    if (all[i].empty()) continue;
    const auto j = nlohmann::json::parse(all[i]);
    headers += j.contains("segment") ? 1 : 0;
    if (j.contains("pick") && j.value("success", false)) last_pick = j["pick"].get<int>();
  }
  CHECK(headers == 1);
  std::ifstream sf(summary);
  const auto sj = nlohmann::json::parse(sf);
  CHECK(sj["journal"]["segment"] == 2);
  CHECK(sj["journal"]["picks_in_segment"].get<int>() == last_pick);
  CHECK(sj["picked"].get<int>() == last_pick);
}

TEST_CASE("systemd notify: READY=1 / WATCHDOG=1 at the interval / STOPPING=1 on SIGTERM - exit 0") {
  const std::string sock = "/tmp/bincell_notify_" + std::to_string(::getpid());
  ::unlink(sock.c_str());
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", sock.c_str());
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  const pid_t pid = spawn({kDaemon, "--config", kConfig, "--set", "sim.lockstep=false", "--set", "sim.objects=3", "--set",
                           "controller.journal=/tmp/bincell_notify_journal.jsonl"},
                          {"NOTIFY_SOCKET=" + sock, "WATCHDOG_USEC=400000"});
  std::vector<std::pair<std::string, std::chrono::steady_clock::time_point>> msgs;
  bool ready = false, stopping = false;
  const auto t0 = std::chrono::steady_clock::now();
  bool termed = false;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60) && !stopping) {
    timeval tv{0, 100000};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    char buf[512];
    const ssize_t n = ::recv(fd, buf, sizeof buf - 1, 0);
    if (n > 0) {
      buf[n] = 0;
      const std::string m(buf);
      msgs.emplace_back(m, std::chrono::steady_clock::now());
      ready |= m.find("READY=1") != std::string::npos;
      stopping |= m.find("STOPPING=1") != std::string::npos;
    }
    int watchdogs = 0;
    for (const auto& [m, t] : msgs) watchdogs += m.find("WATCHDOG=1") != std::string::npos ? 1 : 0;
    if (ready && watchdogs >= 3 && !termed) {
      kill(pid, SIGTERM);
      termed = true;
    }
  }
  CHECK(ready);
  CHECK(stopping);
  CHECK(waitExit(pid, 30) == 0);
  // Watchdog pings came (three or more before the SIGTERM above). How often they come is the
  // feeder's rule, checked on the test's own clock in test_controller ("watchdog"): a gap
  // measured here would be the scheduler's.
  int watchdogs = 0;
  for (const auto& [m, t] : msgs) watchdogs += m.find("WATCHDOG=1") != std::string::npos ? 1 : 0;
  CHECK(watchdogs >= 3);
  ::close(fd);
  ::unlink(sock.c_str());
}

TEST_CASE("Control socket: status / pause / resume and stop through cellctl") {
  const std::string sock = "/tmp/bincell_ctl_" + std::to_string(::getpid()) + ".sock";
  const std::string journal = "/tmp/bincell_ctl_journal_" + std::to_string(::getpid()) + ".jsonl";
  std::remove(journal.c_str());
  // Lockstep, and a bin that takes a while: the cell's time moves only while it waits, so the
  // run outlasts the commands below however busy the machine is (a real-time simulated robot
  // on a loaded machine can time out the link), and the stop ends it.
  const pid_t pid = spawn({kDaemon, "--config", kConfig, "--set", "sim.objects=20", "--set", "sim.mix=mixed", "--set",
                           "sim.lockstep=true", "--set", "controller.control_socket=" + sock, "--set", "controller.journal=" + journal});
  const std::string ctl = std::string(BINCELL_BIN_DIR) + "/cellctl --json --socket " + sock + " ";
  auto call = [&](const std::string& c) {
    std::string out;
    FILE* p = popen((ctl + c + " 2>&1").c_str(), "r");
    char buf[1024];
    while (std::size_t n = fread(buf, 1, sizeof buf, p)) out.append(buf, n);
    pclose(p);
    return out;
  };
  auto json = [&](const std::string& c) {
    const std::string out = call(c);
    try {
      return nlohmann::json::parse(out);
    } catch (const std::exception&) {
      return nlohmann::json{{"raw", out}};
    }
  };
  nlohmann::json st;
  for (int i = 0; i < 1500 && !st.contains("state"); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    st = json("status");
  }
  REQUIRE(st.value("ok", false));
  CHECK(st["pause"] == "running");
  CHECK_FALSE(json("ack-gripper").value("ok", true));  // nothing to acknowledge
  CHECK_FALSE(json("new-bin").value("ok", true));      // only under a paused cell
  const auto p = json("pause");
  CHECK(p.value("ok", false));
  CHECK_THAT(p.value("message", ""), Catch::Contains("held where it is"));
  // Until the state machine reaches its next step boundary it is "pausing", never "running";
  // then "paused", in state Paused.
  nlohmann::json paused;
  for (int i = 0; i < 1500; ++i) {  // a step ends within a motion's time: 30 s is plenty on a loaded machine
    paused = json("status");
    const std::string ps = paused.value("pause", "");
    CHECK((ps == "pausing" || ps == "paused"));
    CHECK(paused.value("paused", false) == (paused.value("state", "") == "Paused"));
    if (ps == "paused") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  CHECK(paused["state"] == "Paused");
  CHECK(paused["pause"] == "paused");
  const auto nb = json("new-bin");
  CHECK(nb.value("ok", false));
  CHECK(json("resume").value("ok", false));
  CHECK_THAT(call("bogus"), Catch::Contains("unknown command"));
  // The readable status (no --json): one fact per line.
  std::string human;
  {
    FILE* p2 = popen((std::string(BINCELL_BIN_DIR) + "/cellctl --socket " + sock + " status 2>&1").c_str(), "r");
    char buf[1024];
    while (std::size_t n = fread(buf, 1, sizeof buf, p2)) human.append(buf, n);
    pclose(p2);
  }
  CHECK_THAT(human, Catch::Contains("state:") && Catch::Contains("picked:") && Catch::Contains("journal:"));
  CHECK_THAT(human, !Catch::Contains("{"));
  CHECK(json("stop").value("ok", false));
  CHECK(waitExit(pid, 30) == 0);
  struct stat sb {};
  CHECK(::stat(sock.c_str(), &sb) != 0);  // removed on exit
  CHECK(readJournal(journal).segments == 2);  // new-bin began a second segment
}

namespace {
// One request to a control socket as the given user (a forked child drops to it); the answer,
// or "connect failed".
std::string askAs(const std::string& path, uid_t uid, gid_t gid, const std::string& cmd) {
  int fds[2];
  REQUIRE(::pipe(fds) == 0);
  char line[64];
  const int line_len = std::snprintf(line, sizeof line, "%s\n", cmd.c_str());
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
  const pid_t pid = fork();
  if (pid == 0) {
    // The child of a threaded process: system calls and stack buffers only (another thread may
    // have held the allocator's lock at the fork).
    ::close(fds[0]);
    char buf[512];
    ssize_t n = -1;
    if (::setgid(gid) == 0 && ::setuid(uid) == 0) {
      const int c = ::socket(AF_UNIX, SOCK_STREAM, 0);
      if (::connect(c, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
        (void)!::send(c, line, static_cast<std::size_t>(line_len), MSG_NOSIGNAL);
        n = ::read(c, buf, sizeof buf);
      }
    }
    if (n > 0) (void)!::write(fds[1], buf, static_cast<std::size_t>(n));
    else (void)!::write(fds[1], "connect failed", 14);
    _exit(0);
  }
  ::close(fds[1]);
  std::string out;
  char buf[512];
  for (ssize_t n; (n = ::read(fds[0], buf, sizeof buf)) > 0;) out.append(buf, static_cast<std::size_t>(n));
  ::close(fds[0]);
  int st = 0;
  ::waitpid(pid, &st, 0);
  return out;
}
}  // namespace

TEST_CASE("Control socket: never replaces a file or a live daemon's socket, replaces a stale one, answers only its users") {
  const std::string dir = "out/test/ctlsock";
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/cell.sock";
  std::filesystem::remove(path);
  std::atomic<bool> pause{false}, stop{false};
  auto status = [] { return std::string(R"({"state":"Idle"})"); };
  {  // a file where the socket should be (a path set to the journal by mistake): kept, refused
    std::ofstream(path) << "journal line\n";
    ControlServer s(path, pause, stop, status);
    CHECK_THROWS_WITH(s.start(), Catch::Contains("is not a socket"));
    std::ifstream in(path);
    std::string line;
    std::getline(in, line);
    CHECK(line == "journal line");
    std::filesystem::remove(path);
  }
  {  // a stale socket (its process died without removing it) is replaced
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
    ::close(fd);
    ControlServer s(path, pause, stop, status);
    CHECK_NOTHROW(s.start());
    // ... and a second daemon on the same path is refused while the first listens.
    ControlServer second(path, pause, stop, status);
    CHECK_THROWS_WITH(second.start(), Catch::Contains("another daemon is listening"));
    CHECK(askAs(path, ::geteuid(), ::getegid(), "status").find("Idle") != std::string::npos);
    // Someone else, even with the mode loosened by hand: not answered, nothing changes. (Only
    // root can become another user for this.)
    if (::geteuid() == 0) {
      ::chmod(path.c_str(), 0666);
      const std::string other = askAs(path, 65534, 65534, "stop");
      CHECK(other.find("not permitted") != std::string::npos);
      CHECK_FALSE(stop.load());
    }
  }
  CHECK_FALSE(std::filesystem::exists(path));  // removed at stop
}

// The pure RSI cycle function: the seeded property test over generated sequences, and the
// cases the invariants are about (bad values, starts outside the limits, refused targets, the
// hold and stop ramps, axis mode inside the box).
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "common/rng.h"
#include "kuka_rsi/rsi_cycle.h"
#include "kuka_rsi/trajectory.h"
#include "rsi_cycle_harness.h"

using namespace cell;
using namespace cell::rsi;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
const double kNaN = std::numeric_limits<double>::quiet_NaN();

void setIpoc(RobFrame& f, uint64_t v) {
  f.ipoc_len = static_cast<uint8_t>(std::snprintf(f.ipoc.data(), f.ipoc.size(), "%llu", static_cast<unsigned long long>(v)));
}

// One cycle at a time against the pure function, as the endpoint would call it.
struct Bench {
  RsiConfig cfg;
  Kinematics kin;
  RsiCycle cyc;
  CycleState s;
  uint64_t ipoc = 100;
  explicit Bench(const RsiConfig& c) : cfg(c), kin(c.kinematics), cyc(c, kin) {}
  RobFrame frame(const Vec6& rist) {
    RobFrame f;
    f.has_rist = true;
    f.rist = rist;
    setIpoc(f, ipoc += 4);
    return f;
  }
  RobFrame axisFrame(const Vec6& q) {
    RobFrame f;
    f.has_aipos = f.has_aspos = true;
    f.aipos = f.aspos = q;
    setIpoc(f, ipoc += 4);
    return f;
  }
  CycleResult step(const RobFrame& f, const CycleRequests& r = {}, ParseResult pr = ParseResult::Ok) {
    return cyc.step(s, pr, f, r);
  }
  // The robot follows the command exactly.
  CycleResult follow(const CycleRequests& r = {}) {
    return cyc.axisMode() ? step(axisFrame(s.m.joints_commanded), r) : step(frame(s.m.commanded), r);
  }
  SenFrame answer(const CycleResult& r) const {
    SenFrame sen;
    std::array<char, 24> ip{};
    uint8_t n = 0;
    REQUIRE(parseSen(s.tx, r.len, cyc.senSchema(), sen, ip, n) == ParseResult::Ok);
    return sen;
  }
  Pose commandedPose() const {
    const Vec6& c = s.m.commanded;
    return poseFromKuka({c[0], c[1], c[2], c[3], c[4], c[5]});
  }
};

RsiConfig cellConfig() {
  RsiConfig c;  // config/cell.yaml's limits: 0.25 m/s, 1 m/s^2, 10 m/s^3, 1.2 mm per 4 ms
  c.lock_memory = false;
  return c;
}

}  // namespace

TEST_CASE("Property: 300,000 generated cycles keep every invariant (seeded, both modes, random limits)") {
  uint64_t cycles = 0, done = 0, ramps = 0, axis_runs = 0;
  std::vector<uint8_t> bytes;
  for (uint64_t seed = 1; cycles < 300000; ++seed) {
    Rng rng(seed);
    bytes.resize(static_cast<std::size_t>(rng.integer(32, 1500)));
    for (auto& b : bytes) b = static_cast<uint8_t>(rng.integer(0, 255));
    test::ByteSource in(bytes.data(), bytes.size());
    const RsiConfig cfg = test::CycleHarness::config(in);
    test::CycleHarness h(cfg);
    const bool ok = h.run(in, 4000);
    INFO("seed " << seed << ": " << h.violation());
    REQUIRE(ok);
    cycles += h.cycles();
    done += h.trajectoriesDone();
    ramps += h.ramps();
    axis_runs += cfg.mode == RsiMode::Axis ? 1 : 0;
  }
  std::printf("property: %llu cycles, %llu motions finished, %llu ramp cycles, %llu axis-mode runs\n",
              static_cast<unsigned long long>(cycles), static_cast<unsigned long long>(done), static_cast<unsigned long long>(ramps),
              static_cast<unsigned long long>(axis_runs));
  // The sequences did what they are for: motions finished, ramps ran, both modes were driven.
  CHECK(done > 50);
  CHECK(ramps > 2000);
  CHECK(axis_runs > 50);
}

TEST_CASE("Non-finite and impossible values in RIst, RSol, AIPos and ASPos are not used: held, counted, three in a row stop") {
  const double bad[] = {kInf, -kInf, kNaN, 1e300, 1e15, -1e15};
  for (int element = 0; element < 4; ++element) {
    for (double v : bad) {
      RsiConfig c = cellConfig();
      c.mode = element >= 2 ? RsiMode::Axis : RsiMode::Cartesian;
      Bench b(c);
      const Vec6 home{650, 0, 900, 0, 0, 180};
      const Vec6 q{0, -90, 90, 0, 90, 0};
      auto good = [&] { return element >= 2 ? b.axisFrame(q) : b.frame(home); };
      REQUIRE(b.step(good()).len > 0);
      REQUIRE(b.s.have_start);
      const Vec6 start = b.s.start;
      for (int k = 0; k < 3; ++k) {
        RobFrame f = good();
        Vec6* el[4] = {&f.rist, &f.rsol, &f.aipos, &f.aspos};
        bool* has[4] = {&f.has_rist, &f.has_rsol, &f.has_aipos, &f.has_aspos};
        *has[element] = true;
        (*el[element])[static_cast<std::size_t>(k % 6)] = v;
        const CycleResult r = b.step(f);
        INFO("element " << element << " value " << v);
        REQUIRE(r.len > 0);  // answered, with the held correction
        for (double x : b.answer(r).correction) CHECK(x == 0.0);
        CHECK(b.s.n.bad_values == static_cast<uint64_t>(k + 1));
        CHECK(b.s.start == start);  // nothing taken from it
        CHECK_FALSE(r.pose_valid);
      }
      // Three in a row (rsi.bad_packets_to_stop): the session holds and stops, with the reason.
      CHECK(b.s.hold_reason == HoldReason::BadValues);
      CHECK(b.s.m.stopping);
      CHECK(b.answer(b.step(good())).stop);
    }
  }
}

TEST_CASE("Extreme values written as text reach the cycle as bad values, never as a hang") {
  Bench b(cellConfig());
  REQUIRE(b.step(b.frame({650, 0, 900, 0, 0, 180})).len > 0);
  for (const char* v : {"inf", "-inf", "nan", "1e300", "1e15"}) {
    char text[300];
    const int n = std::snprintf(text, sizeof text, "<Rob Type=\"KUKA\"><RIst X=\"650\" Y=\"0\" Z=\"900\" A=\"%s\" B=\"0\" C=\"180\"/><IPOC>%llu</IPOC></Rob>", v,
                                static_cast<unsigned long long>(b.ipoc += 4));
    RobFrame f;
    const ParseResult pr = parseRob(text, static_cast<std::size_t>(n), RobSchema{}, f);
    const CycleResult r = b.cyc.step(b.s, pr, f, {});
    REQUIRE(r.len > 0);
    b.s.bad_run = 0;  // one at a time here
  }
  CHECK(b.s.n.bad_values == 5);
  // Arithmetic unwrapping: any finite angle, in bounded time.
  const Vec6 r = xyzabcNear(poseFromKuka({0, 0, 0, 30, 0, 0}), {0, 0, 0, 1e15, -1e15, 1e300});
  CHECK(std::isfinite(r[3]));
  CHECK(std::abs(r[3] - 1e15) <= 180.0 + 1.0);  // 1e15 is not exact in steps of 360, within a turn
  const Vec6 r2 = xyzabcNear(poseFromKuka({0, 0, 0, 30, 0, 0}), {0, 0, 0, kInf, kNaN, 0});
  CHECK(r2[3] == Approx(30));
}

TEST_CASE("A session that starts outside the workspace box holds, says why, and only moves inwards") {
  RsiConfig c = cellConfig();
  c.workspace_max_m = {1.2, 0.6, 0.8};  // the robot starts at z = 0.9 m: 100 mm above the box
  Bench b(c);
  const CycleResult r0 = b.step(b.frame({650, 0, 900, 0, 0, 180}));
  for (double x : b.answer(r0).correction) CHECK(x == 0.0);  // no jump to the box face
  CHECK(b.s.outside_limits);
  CHECK(b.s.hold_reason == HoldReason::StartOutside);
  for (int i = 0; i < 50; ++i) {
    b.follow();
    CHECK(b.s.m.corr[2] == 0.0);
  }
  // A trajectory further out is refused when it is taken; one that goes in is followed.
  Trajectory up, down;
  const Pose from = b.commandedPose();
  Pose above = from, inside = from;
  above.translation().z() = 1.0;
  inside.translation().z() = 0.7;
  REQUIRE(up.build(from, &above, 1, b.cyc.trajectoryLimits(), 1));
  CycleRequests req;
  req.offered = &up;
  b.follow(req);
  CHECK(b.s.m.trajectory_failed);
  CHECK(b.s.m.failure == HoldReason::WorkspaceLimit);
  REQUIRE(down.build(from, &inside, 1, b.cyc.trajectoryLimits(), 2));
  req.offered = &down;
  b.follow(req);
  double excess = b.cyc.boxExcess(b.s.m.commanded.data());
  for (int i = 0; i < 2000 && !b.s.m.trajectory_done; ++i) {
    b.follow();
    const double e = b.cyc.boxExcess(b.s.m.commanded.data());
    REQUIRE(e <= excess + 1e-9);  // never further out
    excess = e;
  }
  CHECK(b.s.m.trajectory_done);
  CHECK_FALSE(b.s.outside_limits);  // inside now
  CHECK(b.s.m.commanded[2] == Approx(700).margin(1e-6));
}

TEST_CASE("Axis mode: a start outside the joint limits holds with the reason, and the Cartesian box holds too") {
  RsiConfig c = cellConfig();
  c.mode = RsiMode::Axis;
  c.kinematics.max_deg[0] = 10;
  Bench b(c);
  const Vec6 q{12, -90, 90, 0, 90, 0};  // A1 2 deg beyond its limit
  const CycleResult r = b.step(b.axisFrame(q));
  for (double x : b.answer(r).correction) CHECK(x == 0.0);
  CHECK(b.s.outside_limits);
  CHECK(b.s.hold_reason == HoldReason::StartOutside);
  // No path from there passes the hand-over check: every IK solution of the start is outside.
  Trajectory t;
  Pose target = b.commandedPose();
  target.translation().x() -= 0.02;
  REQUIRE(t.build(b.commandedPose(), &target, 1, b.cyc.trajectoryLimits(), 1));
  std::string why;
  CHECK_FALSE(axisPathReachable(b.kin, t, b.s.m.joints_commanded, why));
  CHECK(why.find("joint_limit") != std::string::npos);

  // Inside the joint limits, a target above the box is refused when taken: the box binds the
  // flange in axis mode as well (forward kinematics of the commanded joints).
  RsiConfig c2 = cellConfig();
  c2.mode = RsiMode::Axis;
  Bench a(c2);
  a.step(a.axisFrame({0, -90, 90, 0, 90, 0}));
  REQUIRE(a.s.have_start);
  CHECK_FALSE(a.s.outside_limits);
  Pose high = a.commandedPose();
  high.translation().z() = 1.45;  // workspace_max_m z = 1.4
  REQUIRE(t.build(a.commandedPose(), &high, 1, a.cyc.trajectoryLimits(), 2));
  CycleRequests req;
  req.offered = &t;
  a.follow(req);
  CHECK(a.s.m.trajectory_failed);
  CHECK(a.s.m.failure == HoldReason::WorkspaceLimit);
  for (int i = 0; i < 100; ++i) {
    a.follow();
    CHECK(a.cyc.boxExcess(a.s.m.commanded.data()) == 0.0);
  }
}

TEST_CASE("A target the box would cut is never reported reached, and a trajectory from elsewhere is refused") {
  Bench b(cellConfig());
  b.step(b.frame({650, 0, 900, 0, 0, 180}));
  Trajectory t;
  Pose from = b.commandedPose(), target = from;
  target.translation().x() = 1.5;  // beyond workspace_max_m x = 1.2
  REQUIRE(t.build(from, &target, 1, b.cyc.trajectoryLimits(), 7));
  CycleRequests req;
  req.offered = &t;
  b.follow(req);
  CHECK(b.s.m.trajectory_id == 7);
  CHECK(b.s.m.trajectory_failed);
  CHECK_FALSE(b.s.m.trajectory_done);
  Pose elsewhere = from;
  elsewhere.translation().y() += 0.05;  // not where the arm is: a jump
  target = from;
  target.translation().x() += 0.01;
  REQUIRE(t.build(elsewhere, &target, 1, b.cyc.trajectoryLimits(), 8));
  b.follow(req);
  CHECK(b.s.m.failure == HoldReason::StartMismatch);
  CHECK(b.s.n.refused_trajectories == 2);
  // A non-finite target cannot even be built.
  target.translation().x() = kNaN;
  CHECK_FALSE(t.build(from, &target, 1, b.cyc.trajectoryLimits(), 9));
}

namespace {
struct Ramp {
  double distance_mm = 0, duration_s = 0, max_acc = 0, max_jerk = 0;
};
// From full speed on a long move, hold (or stop), and measure the ramp as the robot sees it.
Ramp rampFromFullSpeed(const RsiConfig& c, bool stop) {
  Bench b(c);
  b.step(b.frame({300, -500, 900, 0, 0, 180}));
  Trajectory t;
  Pose target = b.commandedPose();
  target.translation() = Eigen::Vector3d(1.1, 0.5, 0.9);
  REQUIRE(t.build(b.commandedPose(), &target, 1, b.cyc.trajectoryLimits(), 1));
  CycleRequests req;
  req.offered = &t;
  b.follow(req);
  const double vmax = b.cyc.trajectoryLimits().max_velocity_mps * 1e3 * c.cycle_ms * 1e-3;
  for (int i = 0; i < 100000; ++i) {
    b.follow();
    double v = 0;
    for (std::size_t k = 0; k < 3; ++k) v += b.s.m.vel[k] * b.s.m.vel[k];
    if (std::sqrt(v) >= vmax * 0.999) break;  // at full speed
  }
  REQUIRE_FALSE(b.s.m.trajectory_done);
  Ramp r;
  const Vec6 at = b.s.m.commanded;
  Vec6 acc_prev = b.s.m.acc;
  CycleRequests hold;
  (stop ? hold.stop : hold.hold) = true;
  int cycles = 0;
  for (; cycles < 100000; ++cycles) {
    const CycleResult cr = b.follow(hold);
    if (stop && b.s.m.stopping) {
      CHECK(b.answer(cr).stop);
      break;
    }
    if (!stop && !b.s.m.ramping && cycles > 0) break;
    if (!stop) hold.hold = false;
    CHECK_FALSE(b.answer(cr).stop);  // Stop=1 only at rest
    double a = 0, j = 0;
    for (std::size_t k = 0; k < 3; ++k) {
      a += b.s.m.acc[k] * b.s.m.acc[k];
      j += (b.s.m.acc[k] - acc_prev[k]) * (b.s.m.acc[k] - acc_prev[k]);
    }
    acc_prev = b.s.m.acc;
    r.max_acc = std::max(r.max_acc, std::sqrt(a));
    r.max_jerk = std::max(r.max_jerk, std::sqrt(j));
  }
  double d = 0;
  for (std::size_t k = 0; k < 3; ++k) d += (b.s.m.commanded[k] - at[k]) * (b.s.m.commanded[k] - at[k]);
  r.distance_mm = std::sqrt(d);
  r.duration_s = cycles * c.cycle_ms * 1e-3;
  CHECK(b.s.m.trajectory_failed);
  CHECK(b.s.m.failure == HoldReason::Requested);
  return r;
}
}  // namespace

TEST_CASE("Hold and stop from full speed decelerate within the acceleration and jerk limits, then Stop=1") {
  for (const char* which : {"cell", "sim"}) {
    RsiConfig c = cellConfig();
    if (std::string(which) == "sim") {  // config/sim.yaml's limits
      c.limits.max_velocity_mps = 0.8;
      c.limits.max_acceleration_mps2 = 3.0;
      c.limits.max_jerk_mps3 = 30.0;
      c.limits.max_step_mm = 4.0;
    }
    const double dt = c.cycle_ms * 1e-3;
    const double acc = c.limits.max_acceleration_mps2 * 1e3 * dt * dt, jerk = c.limits.max_jerk_mps3 * 1e3 * dt * dt * dt;
    for (bool stop : {false, true}) {
      const Ramp r = rampFromFullSpeed(c, stop);
      INFO(which << (stop ? " stop" : " hold") << ": " << r.distance_mm << " mm in " << r.duration_s << " s");
      CHECK(r.max_acc <= acc * (1 + 1e-9));
      // The jerk limit holds until the last cycle, where the remaining speed (below one cycle's
      // acceleration) is taken at once.
      CHECK(r.max_jerk <= std::max(jerk * (1 + 1e-6), acc));
      const double v = std::min(c.limits.max_velocity_mps, 0.95 * c.limits.max_step_mm * 1e-3 / dt);
      // No shorter than the acceleration allows, and no longer than with a jerk ramp on top.
      CHECK(r.distance_mm >= 0.9 * 1e3 * v * v / (2 * c.limits.max_acceleration_mps2));
      CHECK(r.duration_s <= v / c.limits.max_acceleration_mps2 + c.limits.max_acceleration_mps2 / c.limits.max_jerk_mps3 + 0.05);
      std::printf("ramp %s %s from %.3f m/s: %.1f mm in %.3f s\n", which, stop ? "stop" : "hold", v, r.distance_mm, r.duration_s);
    }
  }
}

TEST_CASE("Sen read back: our answers parse, anything else is refused") {
  SenSchema s;
  SenFrame f;
  f.correction = {1.5, -2.25, 0, 0.1, -0.2, 0.3};
  f.stop = true;
  char buf[512];
  const std::size_t n = writeSen(s, f, "123", 3, buf, sizeof buf);
  SenFrame back;
  std::array<char, 24> ip{};
  uint8_t ipl = 0;
  REQUIRE(parseSen(buf, n, s, back, ip, ipl) == ParseResult::Ok);
  CHECK(back.correction == f.correction);
  CHECK(back.stop);
  CHECK(std::string(ip.data()) == "123");
  for (std::size_t cut = 0; cut < n; ++cut) CHECK(parseSen(buf, cut, s, back, ip, ipl) != ParseResult::Ok);
  std::string bad(buf, n);
  bad.replace(bad.find("1.500000"), 8, "inf     ");
  CHECK(parseSen(bad.data(), bad.size(), s, back, ip, ipl) != ParseResult::Ok);
}

TEST_CASE("A tag that is not an XML name is refused at start - naming its key") {
  for (const char* key : {"sentype", "stop_tag", "digout_tag", "digin_tag", "correction_tag"}) {
    RsiConfig c = cellConfig();
    const std::string bad = "1<bad";
    if (std::string(key) == "sentype") c.sentype = bad;
    if (std::string(key) == "stop_tag") c.stop_tag = bad;
    if (std::string(key) == "digout_tag") c.digout_tag = bad;
    if (std::string(key) == "digin_tag") c.digin_tag = bad;
    if (std::string(key) == "correction_tag") c.correction_tag = "RKorr<";
    const Kinematics kin(c.kinematics);
    INFO(key);
    if (std::string(key) == "correction_tag") CHECK_THROWS_AS(RsiCycle(c, kin), ConfigError);  // validate() names it
    else CHECK_THROWS_WITH(RsiCycle(c, kin), Catch::Contains(std::string("rsi.") + key + ": '1<bad' is not a valid XML tag name"));
  }
}

namespace {
// Translation limits drawn uniformly from [lo, hi] each: speed, acceleration, jerk (in that order).
MotionLimits randomLimits(Rng& rng, const std::array<double, 2>& v, const std::array<double, 2>& a, const std::array<double, 2>& j) {
  MotionLimits l;
  l.max_velocity_mps = rng.uniform(v[0], v[1]);
  l.max_acceleration_mps2 = rng.uniform(a[0], a[1]);
  l.max_jerk_mps3 = rng.uniform(j[0], j[1]);
  return l;
}
}  // namespace

TEST_CASE("The motion floor: the fastest rest-to-rest profile, faster than the quintic, exact where it has a closed form") {
  Rng rng(2212);
  for (int trial = 0; trial < 3000; ++trial) {
    const MotionLimits l = randomLimits(rng, {0.05, 2.0}, {0.1, 20.0}, {1.0, 500.0});
    const double L = std::pow(10.0, rng.uniform(-4, 0.5));
    const double T = Trajectory::fastestDuration(L, 0.0, l);
    INFO(L << " m, v " << l.max_velocity_mps << ", a " << l.max_acceleration_mps2 << ", j " << l.max_jerk_mps3);
    CHECK(T > 0);
    // The quintic 10t^3 - 15t^4 + 6t^5 is one profile within the limits: never faster.
    const double quintic = std::max({1.875 * L / l.max_velocity_mps, std::sqrt(5.7735026919 * L / l.max_acceleration_mps2),
                                     std::cbrt(60.0 * L / l.max_jerk_mps3)});
    CHECK(T <= quintic + 1e-9);
    // Lower bounds each limit alone sets: cruising at v, the bang-bang profile at a, and at j.
    CHECK(T >= L / l.max_velocity_mps - 1e-9);
    CHECK(T >= 2 * std::sqrt(L / l.max_acceleration_mps2) - 1e-9);
    CHECK(T >= std::cbrt(32 * L / l.max_jerk_mps3) - 1e-9);
    // Longer never faster; a speed cap never faster.
    CHECK(Trajectory::fastestDuration(1.5 * L, 0.0, l) >= T);
    CHECK(Trajectory::fastestDuration(L, 0.0, l, 0.5 * l.max_velocity_mps) >= T - 1e-12);
    // All three limits reached: T = L/v + v/a + a/j.
    const double v = l.max_velocity_mps, a = l.max_acceleration_mps2, j = l.max_jerk_mps3;
    if (v >= a * a / j && L >= v * (v / a + a / j)) CHECK(T == Approx(L / v + v / a + a / j).epsilon(1e-9));
  }
  // Rotation counts too: a pure turn takes its angular profile.
  MotionLimits l;
  CHECK(Trajectory::fastestDuration(0.0, M_PI / 2, l) > 0);
}

TEST_CASE("A blended corner costs no time where its segments have room for it, and a run through vias is never faster than one straight stretch of its length (seeded)") {
  Rng rng(2212);
  int roomy = 0, tight = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const MotionLimits l = randomLimits(rng, {0.1, 1.5}, {0.5, 10.0}, {5.0, 100.0});
    const double v = l.max_velocity_mps, a = l.max_acceleration_mps2, j = l.max_jerk_mps3;
    // The longest ramp a corner needs (a reversal: 2 v) covers v (2 v / a + a / j) / 2 of each side.
    const double room = v * (2 * v / a + a / j);
    const bool long_enough = trial % 2 == 0;
    const int n = 2 + static_cast<int>(rng.uniform(0, 3.99));
    Pose at = poseFromXyzAbc({0.6, 0.0, 0.5}, {0, 0, 180});
    const Pose start = at;
    std::vector<Pose> targets;
    std::vector<SegmentOptions> opts(static_cast<std::size_t>(n));
    double length = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d dir = Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)).normalized();
      const double L = long_enough ? room * rng.uniform(1.05, 3.0) : room * rng.uniform(0.02, 0.6);
      at.translation() += L * dir;  // the same orientation throughout: translation only
      targets.push_back(at);
      opts[static_cast<std::size_t>(i)].via = i + 1 < n;
      length += L;
    }
    Trajectory t;
    REQUIRE(t.build(start, targets.data(), n, l, 1, opts.data()));
    INFO("trial " << trial << ", " << n << " segments, " << length << " m, room " << room << " m");
    const double straight = Trajectory::fastestDuration(length, 0.0, l);
    // The progress along the waypoints' polyline is itself a motion within the limits.
    CHECK(t.duration() >= straight - 1e-9);
    if (long_enough) {
      // Each corner is one velocity change while both segments cruise: no time of its own.
      CHECK(t.duration() == Approx(straight).margin(1e-9));
      CHECK(t.blendedSeconds() > 0);
      ++roomy;
    } else {
      ++tight;
    }
  }
  CHECK(roomy >= 100);
  CHECK(tight >= 100);
}

TEST_CASE("Trajectories over generated waypoints: within the limits at every cycle, exact at stops, rounded only at vias, straight where asked") {
  Rng rng(2027);
  int blended = 0, cut_by_straight = 0;
  for (int trial = 0; trial < 400; ++trial) {
    MotionLimits l = randomLimits(rng, {0.1, 1.0}, {0.5, 8.0}, {5.0, 80.0});
    l.max_angular_velocity_dps = rng.uniform(30, 150);
    l.max_angular_acceleration_dps2 = rng.uniform(100, 800);
    l.max_angular_jerk_dps3 = rng.uniform(1000, 8000);
    const int n = 1 + static_cast<int>(rng.uniform(0, 5.99));
    auto randomPose = [&] {
      return poseFromXyzAbc({rng.uniform(0.3, 1.0), rng.uniform(-0.4, 0.4), rng.uniform(0.2, 1.0)},
                            {rng.uniform(-30, 30), rng.uniform(-20, 20), 180 + rng.uniform(-20, 20)});
    };
    const Pose start = randomPose();
    std::vector<Pose> targets;
    std::vector<SegmentOptions> opts(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      targets.push_back(rng.uniform(0, 1) < 0.1 && i > 0 ? targets.back() : randomPose());  // now and then a repeat
      opts[static_cast<std::size_t>(i)].via = i + 1 < n && rng.uniform(0, 1) < 0.6;
      if (rng.uniform(0, 1) < 0.3) opts[static_cast<std::size_t>(i)].cap_mps = rng.uniform(0.05, 1.0);
    }
    // Now and then a segment whose head or tail must stay straight (a press, a lift).
    for (int i = 0; i < n; ++i) {
      const double L = (targets[static_cast<std::size_t>(i)].translation() -
                        (i == 0 ? start : targets[static_cast<std::size_t>(i) - 1]).translation()).norm();
      if (rng.uniform(0, 1) < 0.25) opts[static_cast<std::size_t>(i)].straight_tail_m = rng.uniform(0.1, 0.9) * L;
      else if (rng.uniform(0, 1) < 0.25) opts[static_cast<std::size_t>(i)].straight_head_m = rng.uniform(0.1, 0.9) * L;
    }
    Trajectory t, stops, free;
    REQUIRE(t.build(start, targets.data(), n, l, 1, opts.data()));
    // The straight parts are on their lines: the blend before a tail ends (segmentEnd(i - 1))
    // at least the tail's length before the segment's end, the one after a head starts
    // (segmentStart(i + 1)) at least the head's length into it, and neither end is rounded
    // where the straight part runs up to it; every sample between is on the line.
    {
      std::vector<SegmentOptions> loose = opts;
      for (auto& o : loose) o.straight_head_m = o.straight_tail_m = 0;
      REQUIRE(free.build(start, targets.data(), n, l, 4, loose.data()));
      for (int i = 0; i < n; ++i) {
        const SegmentOptions& o = opts[static_cast<std::size_t>(i)];
        if (!(o.straight_head_m > 0 || o.straight_tail_m > 0)) continue;
        const Eigen::Vector3d p0 = (i == 0 ? start : targets[static_cast<std::size_t>(i) - 1]).translation();
        const Eigen::Vector3d p1 = targets[static_cast<std::size_t>(i)].translation();
        const double L = (p1 - p0).norm();
        const double in = i > 0 ? t.segmentEnd(i - 1) : 0.0;                  // the blend before ends
        const double out = i + 1 < n ? t.segmentStart(i + 1) : t.duration();  // the blend after starts
        auto along = [&](double ts) { return (t.sample(ts).translation() - p0).dot((p1 - p0) / L); };
        if (o.straight_tail_m > 0) {
          CHECK(out >= t.segmentEnd(i) - 1e-12);
          CHECK(L - along(in) >= o.straight_tail_m - 1e-9);
          const double free_in = i > 0 ? free.segmentEnd(i - 1) : 0.0;
          if ((free.sample(free_in).translation() - p1).norm() < o.straight_tail_m - 1e-6) ++cut_by_straight;
        }
        if (o.straight_head_m > 0) {
          CHECK(in <= t.segmentStart(i) + 1e-12);
          CHECK(along(out) >= o.straight_head_m - 1e-9);
          const double free_out = i + 1 < n ? free.segmentStart(i + 1) : free.duration();
          if ((free.sample(free_out).translation() - p0).norm() < o.straight_head_m - 1e-6) ++cut_by_straight;
        }
        for (double ts = in; ts <= out; ts += 0.002) {
          const Eigen::Vector3d p = t.sample(ts).translation() - p0;
          CHECK((p - p.dot((p1 - p0) / L) * (p1 - p0) / L).norm() < 1e-9);
        }
      }
    }
    std::vector<SegmentOptions> no_via = opts;
    for (auto& o : no_via) o.via = false;
    REQUIRE(stops.build(start, targets.data(), n, l, 2, no_via.data()));
    INFO("trial " << trial << ", " << n << " targets");
    // Stopping at each: no faster than the sum of each segment's fastest rest-to-rest duration,
    // and that sum exactly where the segments only translate (a turn and a translation share
    // one profile: the tighter of each limit counts).
    double floor = 0;
    bool turns = false;
    Pose prev = start;
    for (int i = 0; i < n; ++i) {
      const double ang = Eigen::AngleAxisd(prev.linear().transpose() * targets[static_cast<std::size_t>(i)].linear()).angle();
      turns = turns || ang > 1e-9;
      floor += Trajectory::fastestDuration((targets[static_cast<std::size_t>(i)].translation() - prev.translation()).norm(), ang, l,
                                           opts[static_cast<std::size_t>(i)].cap_mps);
      prev = targets[static_cast<std::size_t>(i)];
    }
    CHECK(stops.duration() >= floor - 1e-9);
    if (!turns) CHECK(stops.duration() == Approx(floor).margin(1e-3 * n));
    CHECK(t.duration() <= stops.duration() + 1e-9);
    CHECK(t.blendedSeconds() >= 0);
    blended += t.blendedSeconds() > 0 ? 1 : 0;
    // Sampled at the 4 ms cycle: velocity, acceleration and jerk within the limits (a
    // difference quotient over a cycle is an average of the continuous value).
    const double dt = 0.004;
    Eigen::Vector3d p0 = t.sample(0).translation(), v0(0, 0, 0), a0(0, 0, 0);
    Eigen::Vector3d lo = start.translation(), hi = start.translation();
    for (const Pose& p : targets) lo = lo.cwiseMin(p.translation()), hi = hi.cwiseMax(p.translation());
    double worst_v = 0, worst_a = 0, worst_j = 0;
    for (int k = 1; k * dt <= t.duration() + 3 * dt; ++k) {
      const Eigen::Vector3d p = t.sample(k * dt).translation();
      const Eigen::Vector3d v = (p - p0) / dt, a = (v - v0) / dt, j = (a - a0) / dt;
      worst_v = std::max(worst_v, v.norm() / l.max_velocity_mps);
      worst_a = std::max(worst_a, a.norm() / l.max_acceleration_mps2);
      if (k >= 3) worst_j = std::max(worst_j, j.norm() / l.max_jerk_mps3);
      // Inside the waypoints' box (each corner stays in its triangle).
      CHECK(((p - lo).minCoeff() >= -1e-9 && (hi - p).minCoeff() >= -1e-9));
      p0 = p, v0 = v, a0 = a;
    }
    CHECK(worst_v <= 1.03);
    CHECK(worst_a <= 1.03);
    CHECK(worst_j <= 1.05);
    // Ends exactly at the last target; a stop waypoint is reached exactly (at rest).
    CHECK((t.sample(t.duration()).translation() - targets.back().translation()).norm() < 1e-9);
    CHECK(Eigen::AngleAxisd(t.sample(t.duration()).linear().transpose() * targets.back().linear()).angle() < 1e-9);
    CHECK((t.endPose().translation() - targets.back().translation()).norm() < 1e-12);
  }
  CHECK(blended > 100);  // the vias did shorten many of them
  CHECK(cut_by_straight > 20);  // and many straight parts were kept from a blend that would have rounded them
  // Extreme but finite: a 1e300 m segment and limits at the bottom of their range build (no
  // sampling of an endless trajectory), a via there is simply not blended; NaN is refused.
  MotionLimits l;
  const Pose a = Pose::Identity();
  Pose far = a, mid = a;
  far.translation().x() = 1e300;
  mid.translation().x() = 1.0;
  const Pose two[2] = {mid, far};
  const SegmentOptions via[2] = {{0, true}, {0, false}};
  Trajectory t;
  // Either refused, or built with a finite duration and no blend (never a NaN clock).
  if (t.build(a, two, 2, l, 1, via)) {
    CHECK(std::isfinite(t.duration()));
    CHECK(t.blendedSeconds() == 0);
    CHECK(std::isfinite(t.sample(1.0).translation().x()));
  } else {
    CHECK(t.segments() == 0);
  }
  far.translation().x() = 1e5;  // 100 km: finite, too long to sample for blends
  const Pose two_long[2] = {mid, far};
  REQUIRE(t.build(a, two_long, 2, l, 3, via));
  CHECK(t.blendedSeconds() == 0);
  CHECK(std::isfinite(t.duration()));
  far.translation().x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(t.build(a, &far, 1, l, 2));
  // A straight part that is not a number counts as none; an infinite one leaves the corner no
  // room: it stops there.
  Pose b = a, c = a;
  b.translation().x() = 0.3;
  c.translation() = Eigen::Vector3d(0.3, 0.3, 0);
  const Pose corner[2] = {b, c};
  SegmentOptions plain[2] = {{0, true}, {0, false}}, odd[2] = {{0, true}, {0, false}};
  REQUIRE(t.build(a, corner, 2, l, 5, plain));
  const double rounded_s = t.duration();
  CHECK(t.blendedSeconds() > 0);
  odd[0].straight_head_m = std::numeric_limits<double>::quiet_NaN();
  REQUIRE(t.build(a, corner, 2, l, 6, odd));
  CHECK(t.duration() == Approx(rounded_s).margin(1e-12));
  odd[0].straight_head_m = std::numeric_limits<double>::infinity();
  REQUIRE(t.build(a, corner, 2, l, 7, odd));
  CHECK(t.blendedSeconds() == 0);
  CHECK(std::isfinite(t.duration()));
}

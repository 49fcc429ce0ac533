#pragma once
// Drives the pure RSI cycle (kuka_rsi/rsi_cycle.h) with a sequence decoded from bytes and checks
// the safety invariants on every cycle. One decoder, two sources of bytes: the seeded property
// test (tests/test_rsi_cycle.cpp, bytes from a fixed-seed generator) and the libFuzzer target
// (tests/fuzz/fuzz_rsi_cycle.cpp, bytes from the fuzzer).
//
// The sequence mixes what a robot (or anything on its address) can send and what the
// controller can ask: ordinary cycles, extreme values in RIst / RSol / AIPos / ASPos (inf, nan,
// 1e300, 1e15 as numbers and as text), duplicates, IPOC jumps, parse errors, raw bytes,
// arbitrary finite trajectories (from where the arm is or from elsewhere, inside the box or
// not), holds, stops, and new sessions that start inside or outside the limits.
//
// Invariants, checked after every call of RsiCycle::step():
//  1. a frame with an IPOC gets exactly one answer; parseSen() reads it back as well formed,
//     with that IPOC; a duplicate's answer is the previous answer byte for byte; a frame
//     without an IPOC gets none;
//  2. every number of the answer is finite and in range;
//  3. no correction step exceeds its limit (the first cycle of a session sends 0);
//  4. the commanded flange stays inside the workspace box, the commanded joints inside their
//     limits, except where the session started outside: then no step goes further out;
//  5. the change of the step per cycle stays within the acceleration limit whenever no
//     trajectory is being followed (hold, stop, refusal, bad values), and for the translation
//     always (trajectories are sampled in whole cycles).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>

#include "kuka_rsi/kinematics.h"
#include "kuka_rsi/rsi_cycle.h"
#include "kuka_rsi/rsi_message.h"
#include "kuka_rsi/trajectory.h"

namespace cell::test {

/// Bytes read front to back; zeros once they run out.
class ByteSource {
 public:
  ByteSource(const uint8_t* p, std::size_t n) : p_(p), n_(n) {}
  bool empty() const { return i_ >= n_; }
  uint8_t u8() { return i_ < n_ ? p_[i_++] : 0; }
  uint16_t u16() { return static_cast<uint16_t>(u8() | (u8() << 8)); }
  double unit() { return u16() / 65535.0; }
  double range(double lo, double hi) { return lo + (hi - lo) * unit(); }
  const uint8_t* take(std::size_t& n) {
    n = std::min(n, n_ - std::min(i_, n_));
    const uint8_t* q = p_ + std::min(i_, n_);
    i_ += n;
    return q;
  }

 private:
  const uint8_t* p_;
  std::size_t n_;
  std::size_t i_ = 0;
};

class CycleHarness {
 public:
  using Vec6 = rsi::Vec6;

  /// A config with limits drawn from the bytes (the cycle must hold for any valid config).
  static RsiConfig config(ByteSource& in) {
    RsiConfig c;
    c.mode = (in.u8() & 1) ? RsiMode::Axis : RsiMode::Cartesian;
    c.cycle_ms = (in.u8() & 1) ? 12.0 : 4.0;
    MotionLimits& l = c.limits;
    l.max_velocity_mps = in.range(0.05, 2.0);
    l.max_acceleration_mps2 = in.range(0.2, 20.0);
    l.max_jerk_mps3 = in.range(1.0, 500.0);
    l.max_angular_velocity_dps = in.range(5, 360);
    l.max_angular_acceleration_dps2 = in.range(20, 5000);
    l.max_angular_jerk_dps3 = in.range(100, 100000);
    l.max_step_mm = in.range(0.05, 10.0);
    l.max_step_deg = in.range(0.01, 5.0);
    l.max_axis_step_deg = in.range(0.01, 5.0);
    c.bad_packets_to_stop = 1 + in.u8() % 8;
    c.validate();
    return c;
  }

  explicit CycleHarness(const RsiConfig& cfg) : cfg_(cfg), kin_(cfg.kinematics), cyc_(cfg, kin_) {}

  /// Run ops from `in` until it is empty or `max_cycles` have run. False at the first
  /// violation (violation() says which, with the numbers).
  bool run(ByteSource& in, uint64_t max_cycles) {
    max_cycles_ = max_cycles;
    newSession(in);
    while (!in.empty() && cycles_ < max_cycles && !failed_) op(in);
    return !failed_;
  }
  const char* violation() const { return detail_; }
  uint64_t cycles() const { return cycles_; }
  const rsi::CycleState& state() const { return s_; }
  uint64_t trajectoriesDone() const { return done_; }
  uint64_t ramps() const { return ramps_; }

 private:
  void fail(const char* what, double a = 0, double b = 0) {
    if (failed_) return;
    failed_ = true;
    std::snprintf(detail_, sizeof detail_, "%s cycle %llu: %s (%.9g vs %.9g); ramping %d, following %d, failure %s, hold %s, clamped steps %llu, workspace %llu, joints %llu",
                  cyc_.axisMode() ? "axis" : "cartesian", static_cast<unsigned long long>(cycles_), what, a, b, s_.m.ramping, s_.m.active != nullptr, rsi::toString(s_.m.failure),
                  rsi::toString(s_.hold_reason), static_cast<unsigned long long>(s_.n.clamped_steps),
                  static_cast<unsigned long long>(s_.n.clamped_workspace), static_cast<unsigned long long>(s_.n.clamped_joint_limits));
  }

  // --- what the robot sends -----------------------------------------------------------------
  rsi::RobFrame ordinary() {
    rsi::RobFrame f;
    ipoc_ += static_cast<uint64_t>(cfg_.cycle_ms);
    setIpoc(f, ipoc_);
    if (cyc_.axisMode()) {
      const Vec6 q = s_.have_start ? s_.m.joints_commanded : session_joints_;
      f.has_aipos = f.has_aspos = true;
      f.aipos = f.aspos = q;
      f.has_rist = true;
      f.rist = rsi::xyzabcNear(kin_.forward(q), Vec6{});
    } else {
      f.has_rist = true;
      f.rist = s_.have_start ? s_.m.commanded : session_pose_;
      f.has_rsol = true;
      f.rsol = f.rist;
    }
    f.has_delay = true;
    f.has_digin = true;
    f.digin = vacuum_ ? 1 : 0;
    return f;
  }
  static void setIpoc(rsi::RobFrame& f, uint64_t v) {
    const int n = std::snprintf(f.ipoc.data(), f.ipoc.size(), "%llu", static_cast<unsigned long long>(v));
    f.ipoc_len = static_cast<uint8_t>(n);
  }
  static double extreme(uint8_t k) {
    constexpr double inf = std::numeric_limits<double>::infinity();
    const double v[] = {inf, -inf, std::numeric_limits<double>::quiet_NaN(), 1e300, -1e300, 1e15, -1e15, 1e7, -1e7,
                        5000.0, -1200.0, 1081.0, std::numeric_limits<double>::denorm_min(), 2e3, -2e3, 1e-300};
    return v[k % (sizeof v / sizeof v[0])];
  }

  void newSession(ByteSource& in) {
    rsi::RsiCycle::newSession(s_);
    ipoc_ = 1000 + in.u16();
    // Mostly inside; sometimes the robot starts outside the box or the joint limits.
    const bool outside = (in.u8() % 5) == 0;
    const rsi::CycleLimits& l = cyc_.limits();
    if (cyc_.axisMode()) {
      Vec6 q = cfg_.kinematics.reference_deg;
      for (std::size_t i = 0; i < 6; ++i) q[i] += in.range(-20, 20);
      if (outside) {
        const std::size_t j = in.u8() % 6;
        q[j] = (in.u8() & 1) ? l.joint_max_deg[j] + in.range(0.1, 30) : l.joint_min_deg[j] - in.range(0.1, 30);
      }
      session_joints_ = q;
    } else {
      Vec6 p{};
      for (std::size_t i = 0; i < 3; ++i) {
        const double lo = l.box_min_mm[i], hi = l.box_max_mm[i];
        p[i] = outside && (in.u8() & 1) ? ((in.u8() & 1) ? hi + in.range(1, 500) : lo - in.range(1, 500)) : in.range(lo, hi);
      }
      p[3] = in.range(-180, 180);
      p[4] = in.range(-89, 89);
      p[5] = in.range(-180, 180);
      session_pose_ = p;
    }
  }

  // --- what the controller asks ---------------------------------------------------------------
  void offerTrajectory(ByteSource& in) {
    rsi::Trajectory* t = nullptr;
    for (auto& slot : traj_)
      if (&slot != s_.m.active) t = &slot;
    const int n = 1 + in.u8() % 3;
    Pose targets[3];
    const Vec6 from = s_.have_start ? s_.m.commanded : session_pose_;
    Pose start = poseFromKuka({from[0], from[1], from[2], from[3], from[4], from[5]});
    if ((in.u8() % 8) == 0) start.translation() += Eigen::Vector3d(in.range(-0.1, 0.1), in.range(-0.1, 0.1), 0);  // from elsewhere
    const rsi::CycleLimits& l = cyc_.limits();
    Pose prev = start;
    for (int i = 0; i < n; ++i) {
      const uint8_t kind = in.u8() % 4;
      Eigen::Vector3d p = prev.translation();
      if (kind == 0) p += Eigen::Vector3d(in.range(-0.05, 0.05), in.range(-0.05, 0.05), in.range(-0.05, 0.05));
      else if (kind == 1)
        for (Eigen::Index k = 0; k < 3; ++k) {
          const auto j = static_cast<std::size_t>(k);
          p[k] = in.range(l.box_min_mm[j], l.box_max_mm[j]) * 1e-3;
        }
      else if (kind == 2) p = Eigen::Vector3d(in.range(-3, 3), in.range(-3, 3), in.range(-3, 3));  // anywhere
      else p += Eigen::Vector3d(in.range(-0.005, 0.005), 0, 0);
      Pose q = Pose::Identity();
      q.translation() = p;
      const double turn = (in.u8() & 1) ? in.range(-2, 2) : in.range(-180, 180);
      q.linear() = prev.linear() * Eigen::AngleAxisd(deg2rad(turn), Eigen::Vector3d(in.range(-1, 1), in.range(-1, 1), 1).normalized()).toRotationMatrix();
      targets[i] = q;
      prev = q;
    }
    const double vmax = (in.u8() & 1) ? in.range(0.05, 2.0) : 0.0;
    if (!t->build(start, targets, n, cyc_.trajectoryLimits(vmax), next_id_++)) return;
    if (cyc_.axisMode()) {
      // As the endpoint plans it: reachable, and slowed down below the joints' step limit.
      const rsi::Joints from_q = s_.have_start ? s_.m.joints_commanded : session_joints_;
      double rate = 0;
      if (!reachable(*t, from_q, rate)) return;
      const double f = rsi::axisSlowdown(cfg_, rate);
      if (f < 1.0 && (!t->build(start, targets, n, rsi::slowedBy(cyc_.trajectoryLimits(vmax), f), next_id_++) || !reachable(*t, from_q, rate)))
        return;
    }
    offered_ = t;
  }

  // The op of a byte: the weights keep the arm moving most of the time, so that motions finish
  // and holds, stops and refusals meet it at speed.
  static int opOf(uint8_t b) {
    static constexpr uint8_t kUpper[] = {111, 143, 159, 171, 183, 195, 203, 207, 211, 227, 243, 255};
    int o = 0;
    while (b > kUpper[o]) ++o;
    return o;
  }

  void op(ByteSource& in) {
    switch (opOf(in.u8())) {
      case 0: {
        const int k = 1 + in.u8() % 64;
        for (int i = 0; i < k && !failed_ && cycles_ < max_cycles_; ++i) packet(ordinary(), rsi::ParseResult::Ok);
        break;
      }
      case 1: offerTrajectory(in); break;
      case 2: {  // an extreme value in one element
        rsi::RobFrame f = ordinary();
        const uint8_t e = in.u8();
        Vec6* el[4] = {&f.rist, &f.rsol, &f.aipos, &f.aspos};
        bool* has[4] = {&f.has_rist, &f.has_rsol, &f.has_aipos, &f.has_aspos};
        *has[e % 4] = true;
        (*el[e % 4])[(e / 4) % 6] = extreme(in.u8());
        packet(f, rsi::ParseResult::Ok);
        break;
      }
      case 3: packet(last_frame_, last_parse_); break;  // the same datagram again
      case 4: {  // an IPOC jump, forwards or back
        const uint16_t j = in.u16();
        ipoc_ = (in.u8() & 1) ? ipoc_ + j : (ipoc_ > j ? ipoc_ - j : 1);
        packet(ordinary(), rsi::ParseResult::Ok);
        break;
      }
      case 5: {  // a parse error, with or without the IPOC
        rsi::RobFrame f = ordinary();
        if (in.u8() & 1) f.ipoc_len = 0;
        const rsi::ParseResult bad[] = {rsi::ParseResult::BadNumber, rsi::ParseResult::Malformed, rsi::ParseResult::Truncated,
                                        rsi::ParseResult::TrailingData};
        packet(f, bad[in.u8() % 4]);
        break;
      }
      case 6: hold_ = true; break;
      case 7: stop_ = (in.u8() % 4) == 0; break;  // a stop is rare: it ends the session's motion
      case 8: newSession(in); break;
      case 9: {  // raw bytes, parsed as the endpoint would
        std::size_t n = in.u8() % 96;
        const uint8_t* b = in.take(n);
        rsi::RobFrame f;
        const rsi::ParseResult pr = rsi::parseRob(reinterpret_cast<const char*>(b), n, cyc_.robSchema(), f);
        packet(f, pr);
        break;
      }
      case 10: {  // extreme numbers as the robot would write them
        static const char* const kText[] = {"inf", "-inf", "nan", "NaN", "1e300", "-1e300", "1e15", "1e308", "-0", "1e-320", "+5", "0x10"};
        char b[400];
        ipoc_ += static_cast<uint64_t>(cfg_.cycle_ms);
        const char* v = kText[in.u8() % 12];
        const char* el = cyc_.axisMode() ? ((in.u8() & 1) ? "AIPos" : "ASPos") : ((in.u8() & 1) ? "RIst" : "RSol");
        const char* attr = cyc_.axisMode() ? "A1" : "X";
        const int n = std::snprintf(b, sizeof b, "<Rob Type=\"KUKA\"><%s %s=\"%s\" %s/><IPOC>%llu</IPOC></Rob>", el, attr, v,
                                    cyc_.axisMode() ? "A2=\"-90\" A3=\"90\" A4=\"0\" A5=\"90\" A6=\"0\"" : "Y=\"0\" Z=\"700\" A=\"0\" B=\"0\" C=\"180\"",
                                    static_cast<unsigned long long>(ipoc_));
        rsi::RobFrame f;
        const rsi::ParseResult pr = rsi::parseRob(b, static_cast<std::size_t>(n), cyc_.robSchema(), f);
        packet(f, pr);
        break;
      }
      default: vacuum_ = !vacuum_; break;
    }
  }

  // As the endpoint hands a trajectory over in axis mode (rsi::axisPathReachable: a nearest
  // branch IK chain from the arm's joints, within the limits, no joint jumping), but at the
  // cycle's own sample times and only over the part this run can reach: a short run does not pay
  // for checking a long path.
  bool reachable(const rsi::Trajectory& t, const rsi::Joints& from, double& max_rate_dps) const {
    max_rate_dps = 0;
    const double dt = cfg_.cycle_ms * 1e-3;
    const double horizon = static_cast<double>(max_cycles_ - std::min(max_cycles_, cycles_) + 2) * cfg_.cycle_ms * 1e-3;
    const double end = std::min(t.duration(), horizon);
    rsi::Joints q = from;
    for (int k = 0;; ++k) {
      const double tc = std::min(k * dt, end);
      rsi::Joints next{};
      if (kin_.inverse(t.sample(tc), q, next) != rsi::IkStatus::Ok) return false;
      for (std::size_t i = 0; i < 6; ++i) {
        if (std::abs(next[i] - q[i]) > (k > 0 ? 30.0 : 0.01)) return false;
        if (k > 0) max_rate_dps = std::max(max_rate_dps, std::abs(next[i] - q[i]) / dt);
      }
      q = next;
      if (tc >= end) return true;
    }
  }

  // --- one cycle and its checks ---------------------------------------------------------------
  void packet(const rsi::RobFrame& f, rsi::ParseResult pr) {
    rsi::CycleRequests req;
    req.offered = offered_;
    req.hold = hold_;
    req.stop = stop_;
    req.vacuum = vacuum_;
    const rsi::CycleState before = s_;
    const rsi::CycleResult r = cyc_.step(s_, pr, f, req);
    if (r.fresh) {
      offered_ = nullptr;
      hold_ = false;
    }
    ++cycles_;
    last_frame_ = f;
    last_parse_ = pr;
    check(before, f, r);
    if (s_.m.ramping) ++ramps_;
    if (s_.m.trajectory_done && !before.m.trajectory_done) ++done_;
  }

  void check(const rsi::CycleState& b, const rsi::RobFrame& f, const rsi::CycleResult& r) {
    const rsi::CycleLimits& l = cyc_.limits();
    // 1. one answer, well formed, echoing the IPOC; none without an IPOC.
    if (f.ipoc_len == 0) {
      if (r.len != 0) fail("answer to a frame without an IPOC");
      return;
    }
    if (r.len == 0 || r.len > sizeof s_.tx) return fail("no answer to a frame with an IPOC", static_cast<double>(r.len));
    rsi::SenFrame sen;
    std::array<char, 24> ipoc{};
    uint8_t ipoc_len = 0;
    const rsi::ParseResult pr = rsi::parseSen(s_.tx, r.len, cyc_.senSchema(), sen, ipoc, ipoc_len);
    if (pr != rsi::ParseResult::Ok) return fail(rsi::toString(pr), static_cast<double>(r.len));
    if (ipoc_len != f.ipoc_len || std::memcmp(ipoc.data(), f.ipoc.data(), ipoc_len) != 0) return fail("IPOC not echoed");
    if (r.duplicate) {
      if (r.len != last_len_ || std::memcmp(s_.tx, last_tx_, r.len) != 0) return fail("a duplicate got another answer");
    }
    std::memcpy(last_tx_, s_.tx, r.len);
    last_len_ = r.len;
    // 2. finite and in range (parseSen refuses non-finite numbers).
    for (std::size_t i = 0; i < 6; ++i) {
      if (!std::isfinite(s_.m.corr[i])) return fail("non-finite correction", static_cast<double>(i));
      if (std::abs(sen.correction[i] - (s_.have_start ? s_.m.corr[i] : 0.0)) > 1e-6) return fail("sent != state", sen.correction[i], s_.m.corr[i]);
      if (std::abs(s_.m.corr[i]) > 20000.0) return fail("correction out of range", s_.m.corr[i]);
    }
    if (!s_.have_start) return;
    const Vec6 pc = b.have_start ? b.m.corr : Vec6{};
    if (!b.have_start) {
      for (double c : s_.m.corr)
        if (c != 0.0) return fail("the first cycle of a session moves", c);
      return;
    }
    // 3. the step limit.
    const double tol = 1e-9;
    if (cyc_.axisMode()) {
      for (std::size_t i = 0; i < 6; ++i)
        if (std::abs(s_.m.corr[i] - pc[i]) > l.axis_step_deg + tol) return fail("axis step", std::abs(s_.m.corr[i] - pc[i]), l.axis_step_deg);
    } else {
      double d2 = 0;
      for (std::size_t i = 0; i < 3; ++i) d2 += (s_.m.corr[i] - pc[i]) * (s_.m.corr[i] - pc[i]);
      if (std::sqrt(d2) > l.step_mm * (1 + 1e-12) + tol) return fail("translation step", std::sqrt(d2), l.step_mm);
      for (std::size_t i = 3; i < 6; ++i)
        if (std::abs(s_.m.corr[i] - pc[i]) > l.step_deg + tol) return fail("angle step", std::abs(s_.m.corr[i] - pc[i]), l.step_deg);
    }
    // 4. the box and the joint limits (no step further out).
    const double eb = cyc_.boxExcess(b.m.commanded.data()), ea = cyc_.boxExcess(s_.m.commanded.data());
    if (ea > 1e-6 && ea > eb + 1e-6) return fail("left the workspace box", ea, eb);
    if (cyc_.axisMode()) {
      const double jb = cyc_.jointExcess(b.m.joints_commanded), ja = cyc_.jointExcess(s_.m.joints_commanded);
      if (ja > 1e-6 && ja > jb + 1e-6) return fail("left the joint limits", ja, jb);
    }
    // 5. acceleration of the flange: when nothing is followed, and for the translation always
    //    in Cartesian mode (trajectories are sampled in whole cycles; in axis mode the joint
    //    step clamp may bend a followed path near a singularity).
    if (r.duplicate) return;
    Vec6 dv{};
    for (std::size_t i = 0; i < 6; ++i) dv[i] = s_.m.vel[i] - b.m.vel[i];
    auto n3 = [&](std::size_t o) { return std::sqrt(dv[o] * dv[o] + dv[o + 1] * dv[o + 1] + dv[o + 2] * dv[o + 2]); };
    const bool following = s_.m.active != nullptr;
    const double slack = cyc_.axisMode() ? 1e-6 : 1e-9;  // axis mode: forward kinematics of IK, rounding
    if ((!following || !cyc_.axisMode()) && n3(0) > l.acc_mm * (1 + 1e-6) + slack)
      return fail(following ? "translation acceleration while following" : "translation acceleration in a ramp", n3(0), l.acc_mm);
    if (!following && n3(3) > l.acc_deg * (1 + 1e-6) + slack) return fail("angular acceleration in a ramp", n3(3), l.acc_deg);
  }

  RsiConfig cfg_;
  rsi::Kinematics kin_;
  rsi::RsiCycle cyc_;
  rsi::CycleState s_;
  std::array<rsi::Trajectory, 3> traj_{};
  const rsi::Trajectory* offered_ = nullptr;
  bool hold_ = false, stop_ = false, vacuum_ = false;
  uint64_t next_id_ = 1;
  uint64_t ipoc_ = 1000;
  Vec6 session_pose_{650, 0, 700, 0, 0, 180};
  Vec6 session_joints_{0, -90, 90, 0, 90, 0};
  rsi::RobFrame last_frame_{};
  rsi::ParseResult last_parse_ = rsi::ParseResult::Empty;
  char last_tx_[1024] = {};
  std::size_t last_len_ = 0;
  uint64_t cycles_ = 0, done_ = 0, ramps_ = 0, max_cycles_ = 0;
  bool failed_ = false;
  char detail_[512] = {};
};

}  // namespace cell::test

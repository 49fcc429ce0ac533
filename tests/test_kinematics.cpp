// Kinematics of the shipped KR 5 arc: forward kinematics against an independent chain of
// homogeneous transforms (joint origins and axes as a robot description lists them) and
// against positions checked by hand; inverse kinematics round trips over random joints.
#include <catch2/catch.hpp>
#include <random>

#include "kuka_rsi/kinematics.h"

using namespace cell;
using namespace cell::rsi;

namespace {

// The KR 5 arc as a robot description lists it: each joint's origin in its parent link
// (metres) and its rotation axis; all joints zero = upper arm and forearm horizontal.
// The flange frame is the last link turned +90 deg about y (z out of the flange).
Pose referenceChain(const Joints& q_deg) {
  struct J {
    Eigen::Vector3d origin, axis;
  };
  const J chain[6] = {{{0, 0, 0}, {0, 0, -1}},     {{0.18, 0, 0.4}, {0, 1, 0}}, {{0.6, 0, 0}, {0, 1, 0}},
                      {{0, 0, 0.12}, {-1, 0, 0}},  {{0.62, 0, 0}, {0, 1, 0}},   {{0, 0, 0}, {-1, 0, 0}}};
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (int i = 0; i < 6; ++i) {
    Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
    step.block<3, 1>(0, 3) = chain[i].origin;
    step.block<3, 3>(0, 0) = Eigen::AngleAxisd(deg2rad(q_deg[static_cast<std::size_t>(i)]), chain[i].axis).toRotationMatrix();
    T = T * step;
  }
  Eigen::Matrix4d flange = Eigen::Matrix4d::Identity();
  flange(0, 3) = 0.115;
  flange.block<3, 3>(0, 0) = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  Pose out;
  out.matrix() = T * flange;
  return out;
}

double posErr(const Pose& a, const Pose& b) { return (a.translation() - b.translation()).norm(); }
double rotErrDeg(const Pose& a, const Pose& b) {
  return rad2deg(Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle());
}

Joints randomJoints(std::mt19937& g, const KinematicsConfig& c) {
  Joints q;
  for (std::size_t i = 0; i < 6; ++i) q[i] = std::uniform_real_distribution<double>(c.min_deg[i], c.max_deg[i])(g);
  return q;
}

}  // namespace

TEST_CASE("KR 5 arc forward kinematics matches hand-checked positions") {
  const Kinematics k;
  // Home: upper arm up, forearm forward, flange facing forward.
  Pose p = k.forward({0, -90, 90, 0, 0, 0});
  CHECK(p.translation().isApprox(Eigen::Vector3d(0.915, 0, 1.120), 1e-9));
  CHECK(p.linear().col(2).isApprox(Eigen::Vector3d(1, 0, 0), 1e-9));
  const KukaPose kp = kukaFromPose(p);
  CHECK(kp.b_deg == Approx(90).margin(1e-6));  // what the pendant shows at home
  // A5 +90: the flange turns down.
  p = k.forward({0, -90, 90, 0, 90, 0});
  CHECK(p.translation().isApprox(Eigen::Vector3d(0.800, 0, 1.005), 1e-9));
  CHECK(p.linear().col(2).isApprox(Eigen::Vector3d(0, 0, -1), 1e-9));
  // A1 +90 turns clockwise seen from above: forward becomes -y.
  p = k.forward({90, -90, 90, 0, 0, 0});
  CHECK(p.translation().isApprox(Eigen::Vector3d(0, -0.915, 1.120), 1e-9));
  // All zero: the arm stretched forward, forearm 120 mm above the upper arm.
  p = k.forward({0, 0, 0, 0, 0, 0});
  CHECK(p.translation().isApprox(Eigen::Vector3d(1.515, 0, 0.520), 1e-9));
  // A2 -45 lifts the upper arm.
  CHECK(k.wristCentre({0, -45, 45, 0, 0, 0}).z() > k.wristCentre({0, 0, 0, 0, 0, 0}).z() + 0.3);
}

TEST_CASE("Forward kinematics agrees with the independent transform chain over random joints") {
  const Kinematics k;
  std::mt19937 g(7);
  double worst_p = 0, worst_r = 0;
  for (int i = 0; i < 2000; ++i) {
    const Joints q = randomJoints(g, k.config());
    const Pose a = k.forward(q), b = referenceChain(q);
    worst_p = std::max(worst_p, posErr(a, b));
    worst_r = std::max(worst_r, rotErrDeg(a, b));
  }
  CHECK(worst_p < 1e-12);
  CHECK(worst_r < 1e-9);
}

TEST_CASE("Inverse kinematics round trips and every valid branch reproduces the pose") {
  KinematicsConfig c;
  c.reach_margin_m = 0;  // random joints include the stretched arm
  const Kinematics k(c);
  std::mt19937 g(11);
  int tested = 0, recovered = 0, branches_ok = 0;
  double worst_p = 0, worst_r = 0, worst_q = 0;
  for (int i = 0; i < 3000; ++i) {
    const Joints q = randomJoints(g, k.config());
    if (k.check(q) != IkStatus::Ok) continue;
    if (std::hypot(k.wristCentre(q).x(), k.wristCentre(q).y()) < 0.02) continue;  // on the A1 axis
    ++tested;
    const Pose T = k.forward(q);
    std::array<IkBranch, Kinematics::kBranches> all;
    k.inverseAll(T, q, all);
    bool found = false;
    for (const auto& b : all) {
      if (b.status != IkStatus::Ok) continue;
      ++branches_ok;
      const Pose Tb = k.forward(b.q);
      worst_p = std::max(worst_p, posErr(T, Tb));
      worst_r = std::max(worst_r, rotErrDeg(T, Tb));
      double dq = 0;
      for (std::size_t j = 0; j < 6; ++j) dq = std::max(dq, std::abs(b.q[j] - q[j]));
      if (dq < 1e-6) found = true;
    }
    Joints nearest{};
    REQUIRE(k.inverse(T, q, nearest) == IkStatus::Ok);
    double dq = 0;
    for (std::size_t j = 0; j < 6; ++j) dq = std::max(dq, std::abs(nearest[j] - q[j]));
    worst_q = std::max(worst_q, dq);
    if (found) ++recovered;
  }
  REQUIRE(tested > 1500);
  CHECK(recovered == tested);  // the original joints are always among the branches
  CHECK(worst_q < 1e-6);       // and the nearest branch to them is them
  CHECK(worst_p < 1e-9);
  CHECK(worst_r < 1e-6);
  CHECK(branches_ok > 2 * tested);  // typical poses have several valid configurations
}

TEST_CASE("Branches differ in shoulder elbow and wrist and the nearest follows the reference") {
  const Kinematics k;
  const Joints q{20, -70, 100, 30, 60, -40};
  const Pose T = k.forward(q);
  std::array<IkBranch, Kinematics::kBranches> all;
  k.inverseAll(T, q, all);
  // The wrist flip of the same arm: A4 + 180, A5 negated, A6 + 180.
  Joints flipped{};
  bool have_flip = false;
  for (const auto& b : all)
    if (b.status == IkStatus::Ok && std::abs(b.q[4] + 60) < 1e-6) {
      flipped = b.q;
      have_flip = true;
    }
  REQUIRE(have_flip);
  CHECK(std::abs(std::abs(flipped[3] - 30) - 180) < 1e-6);
  Joints out{};
  REQUIRE(k.inverse(T, flipped, out) == IkStatus::Ok);
  CHECK(out[4] == Approx(-60).margin(1e-6));  // nearest to the flipped reference
  REQUIRE(k.inverse(T, q, out) == IkStatus::Ok);
  CHECK(out[4] == Approx(60).margin(1e-6));
  // A6 turns through +-350: a reference at +300 selects the turn near it.
  Joints ref = q;
  ref[5] = 300;
  REQUIRE(k.inverse(T, ref, out) == IkStatus::Ok);
  CHECK(out[5] == Approx(-40 + 360).margin(1e-6));
}

TEST_CASE("Joint limits wrist singularity reach and bad poses are reported") {
  const Kinematics k;
  CHECK(k.check({0, -90, 90, 0, 60, 0}) == IkStatus::Ok);
  CHECK(k.check({160, -90, 90, 0, 60, 0}) == IkStatus::JointLimit);
  CHECK(k.check({0, -90, -20, 0, 60, 0}) == IkStatus::JointLimit);
  CHECK(k.check({0, -90, 90, 0, 3, 0}) == IkStatus::WristSingular);
  CHECK(k.check({0, -90, 90, 0, -3, 0}) == IkStatus::WristSingular);
  // The straight-out home pose is the wrist singularity (A5 = 0): the branch itself says so,
  // and A4 keeps the reference value.
  std::array<IkBranch, Kinematics::kBranches> all;
  const Joints home{0, -90, 90, 25, 0, 0};
  k.inverseAll(k.forward(home), home, all);
  bool saw = false;
  for (const auto& b : all)
    if (b.status == IkStatus::WristSingular && std::abs(b.q[0]) < 1e-6 && std::abs(b.q[1] + 90) < 1e-6) {
      saw = true;
      CHECK(b.q[3] == Approx(25).margin(1e-6));
      CHECK(posErr(k.forward(b.q), k.forward(home)) < 1e-9);
    }
  CHECK(saw);
  Joints out{};
  Pose far = Pose::Identity();
  far.translation() = Eigen::Vector3d(2.0, 0, 0.5);
  CHECK(k.inverse(far, home, out) == IkStatus::OutOfReach);
  Pose nan = Pose::Identity();
  nan.translation().x() = std::nan("");
  CHECK(k.inverse(nan, home, out) == IkStatus::NotFinite);
  // A pose reachable only with A1 beyond its limit: behind the robot at +170 deg.
  const Joints behind{170, -80, 100, 0, 60, 0};
  const IkStatus s = k.inverse(k.forward(behind), behind, out);
  if (s == IkStatus::Ok) CHECK(std::abs(out[0]) <= 155.0);  // only the over-the-top branch is left
  else CHECK(s == IkStatus::JointLimit);
}

TEST_CASE("A base frame in the robot root moves every pose consistently") {
  KinematicsConfig c;
  c.base_in_root.xyz_m = {0.1, -0.2, 0.05};
  c.base_in_root.abc_deg = {30, 0, 0};
  const Kinematics moved(c), plain;
  const Joints q{10, -80, 95, 5, 50, 20};
  const Pose T_root_B = c.base_in_root.pose();
  CHECK(posErr(T_root_B * moved.forward(q), plain.forward(q)) < 1e-12);
  Joints out{};
  REQUIRE(moved.inverse(moved.forward(q), q, out) == IkStatus::Ok);
  for (std::size_t i = 0; i < 6; ++i) CHECK(out[i] == Approx(q[i]).margin(1e-6));
}

#include <catch2/catch.hpp>
#include <cmath>

#include "common/geometry.h"

using cell::deg2rad;

namespace {
// Hand-written elementary rotations (independent of Eigen's AngleAxis).
Eigen::Matrix3d rz(double a) {
  Eigen::Matrix3d m;
  m << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
  return m;
}
Eigen::Matrix3d ry(double b) {
  Eigen::Matrix3d m;
  m << std::cos(b), 0, std::sin(b), 0, 1, 0, -std::sin(b), 0, std::cos(b);
  return m;
}
Eigen::Matrix3d rx(double c) {
  Eigen::Matrix3d m;
  m << 1, 0, 0, 0, std::cos(c), -std::sin(c), 0, std::sin(c), std::cos(c);
  return m;
}
}  // namespace

TEST_CASE("KUKA A B C is Rz(A) Ry(B) Rx(C)") {
  // Hand-computed: A = 90 deg turns x onto y; B = 90 deg turns x onto -z; C = 90 turns y onto z.
  const Eigen::Matrix3d a90 = cell::rotationFromAbc(deg2rad(90), 0, 0);
  CHECK((a90 * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm() < 1e-12);
  const Eigen::Matrix3d b90 = cell::rotationFromAbc(0, deg2rad(90), 0);
  CHECK((b90 * Eigen::Vector3d::UnitX() + Eigen::Vector3d::UnitZ()).norm() < 1e-12);
  const Eigen::Matrix3d c90 = cell::rotationFromAbc(0, 0, deg2rad(90));
  CHECK((c90 * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitZ()).norm() < 1e-12);
  // Tool pointing down: A=0, B=0, C=180 maps flange z onto -z of the base.
  const Eigen::Matrix3d down = cell::rotationFromAbc(0, 0, deg2rad(180));
  CHECK((down * Eigen::Vector3d::UnitZ() + Eigen::Vector3d::UnitZ()).norm() < 1e-12);
}

TEST_CASE("KUKA angles round-trip over a grid including gimbal lock") {
  int checked = 0;
  for (int a = -180; a <= 180; a += 30) {
    for (int b = -90; b <= 90; b += 15) {
      for (int c = -180; c <= 180; c += 30) {
        const Eigen::Matrix3d ref = rz(deg2rad(a)) * ry(deg2rad(b)) * rx(deg2rad(c));
        const Eigen::Matrix3d r = cell::rotationFromAbc(deg2rad(a), deg2rad(b), deg2rad(c));
        REQUIRE((r - ref).norm() < 1e-12);
        const Eigen::Vector3d abc = cell::abcFromRotation(r);
        // Whatever angles come back must describe the same rotation.
        const Eigen::Matrix3d back = rz(abc.x()) * ry(abc.y()) * rx(abc.z());
        REQUIRE((back - ref).norm() < 1e-9);
        REQUIRE(abc.x() > -cell::kPi);
        REQUIRE(abc.x() <= cell::kPi);
        REQUIRE(std::abs(abc.y()) <= cell::kPi / 2 + 1e-12);
        if (std::abs(b) == 90) {
          CHECK(abc.z() == 0.0);  // the documented convention at gimbal lock
        } else if (std::abs(a) != 180 && std::abs(c) != 180) {
          CHECK(abc.x() == Approx(deg2rad(a)).margin(1e-9));
          CHECK(abc.y() == Approx(deg2rad(b)).margin(1e-9));
          CHECK(abc.z() == Approx(deg2rad(c)).margin(1e-9));
        }
        ++checked;
      }
    }
  }
  CHECK(checked == 13 * 13 * 13);
}

TEST_CASE("KUKA pose in mm/deg converts to SI and back") {
  const cell::KukaPose k{612.5, -40.25, 455.0, 179.5, 0.25, -179.75};
  const cell::Pose p = cell::poseFromKuka(k);
  CHECK(p.translation().x() == Approx(0.6125));
  CHECK(p.translation().y() == Approx(-0.04025));
  CHECK(p.translation().z() == Approx(0.455));
  const cell::KukaPose k2 = cell::kukaFromPose(p);
  CHECK(k2.x_mm == Approx(k.x_mm));
  CHECK(k2.a_deg == Approx(k.a_deg));
  CHECK(k2.b_deg == Approx(k.b_deg));
  CHECK(k2.c_deg == Approx(k.c_deg));
}

TEST_CASE("Transform naming: T_A_B maps B points into A and composes left to right") {
  const cell::Pose T_B_E = cell::poseFromXyzAbc({1, 0, 0}, {90, 0, 0});
  const cell::Pose T_E_L = cell::poseFromXyzAbc({0, 0.5, 0}, {0, 0, 0});
  const Eigen::Vector3d p_L(0.1, 0, 0);
  const Eigen::Vector3d p_B = (T_B_E * T_E_L) * p_L;
  // E is rotated 90 deg about z: E's x is B's y and E's y is B's -x.
  CHECK((p_B - Eigen::Vector3d(1 - 0.5, 0.1, 0)).norm() < 1e-12);
}

TEST_CASE("Pose interpolation is linear in position and slerp in orientation") {
  const cell::Pose a = cell::poseFromXyzAbc({0, 0, 0}, {0, 0, 0});
  const cell::Pose b = cell::poseFromXyzAbc({1, 2, 3}, {90, 0, 0});
  const cell::Pose m = cell::interpolate(a, b, 0.5);
  CHECK((m.translation() - Eigen::Vector3d(0.5, 1, 1.5)).norm() < 1e-12);
  CHECK(cell::abcFromRotation(m.linear()).x() == Approx(deg2rad(45)));
}

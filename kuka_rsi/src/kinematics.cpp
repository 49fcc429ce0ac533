#include "kuka_rsi/kinematics.h"

#include <algorithm>
#include <cmath>

namespace cell::rsi {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

Matrix3d rx(double t) { return Eigen::AngleAxisd(t, Vector3d::UnitX()).toRotationMatrix(); }
Matrix3d ry(double t) { return Eigen::AngleAxisd(t, Vector3d::UnitY()).toRotationMatrix(); }
Matrix3d rz(double t) { return Eigen::AngleAxisd(t, Vector3d::UnitZ()).toRotationMatrix(); }

// KUKA joint directions against the right-handed axes of the chain: A1, A4 and A6 turn
// about the negative axis.
constexpr std::array<double, 6> kSign{-1, 1, 1, -1, 1, -1};

double wrap180(double d) {
  d = std::fmod(d, 360.0);
  if (d > 180.0) d -= 360.0;
  if (d <= -180.0) d += 360.0;
  return d;
}

bool allFinite(const Pose& p) { return p.matrix().allFinite(); }

}  // namespace

const char* toString(IkStatus s) {
  switch (s) {
    case IkStatus::Ok: return "ok";
    case IkStatus::OutOfReach: return "out_of_reach";
    case IkStatus::JointLimit: return "joint_limit";
    case IkStatus::WristSingular: return "wrist_singular";
    case IkStatus::NotFinite: return "not_finite";
  }
  return "?";
}

Kinematics::Kinematics(const KinematicsConfig& cfg) : cfg_(cfg) {
  T_root_B_ = cfg.base_in_root.pose();
  T_B_root_ = T_root_B_.inverse();
}

Vector3d Kinematics::wristCentre(const Joints& q) const noexcept {
  const double t1 = kSign[0] * deg2rad(q[0]), t2 = deg2rad(q[1]), t3 = deg2rad(q[2]);
  const Matrix3d r1 = rz(t1);
  const Vector3d shoulder = r1 * Vector3d(cfg_.shoulder_offset_m, 0, cfg_.shoulder_height_m);
  const Vector3d elbow = shoulder + r1 * ry(t2) * Vector3d(cfg_.upper_arm_m, 0, 0);
  const Vector3d w = elbow + r1 * ry(t2 + t3) * Vector3d(cfg_.forearm_m, 0, cfg_.elbow_offset_m);
  return T_B_root_ * w;
}

Pose Kinematics::forward(const Joints& q) const noexcept {
  double t[6];
  for (std::size_t i = 0; i < 6; ++i) t[i] = kSign[i] * deg2rad(q[i]);
  const Matrix3d r1 = rz(t[0]);
  const Vector3d shoulder = r1 * Vector3d(cfg_.shoulder_offset_m, 0, cfg_.shoulder_height_m);
  const Vector3d elbow = shoulder + r1 * ry(t[1]) * Vector3d(cfg_.upper_arm_m, 0, 0);
  const Matrix3d r3 = r1 * ry(t[1] + t[2]);
  const Vector3d w = elbow + r3 * Vector3d(cfg_.forearm_m, 0, cfg_.elbow_offset_m);
  const Matrix3d rw = r3 * rx(t[3]) * ry(t[4]) * rx(t[5]);
  Pose T = Pose::Identity();
  T.translation() = w + rw * Vector3d(cfg_.flange_m, 0, 0);
  T.linear() = rw * ry(kPi / 2);  // flange z along the last link
  return T_B_root_ * T;
}

IkStatus Kinematics::check(const Joints& q) const noexcept {
  for (std::size_t i = 0; i < 6; ++i) {
    if (!std::isfinite(q[i])) return IkStatus::NotFinite;
    if (q[i] < cfg_.min_deg[i] || q[i] > cfg_.max_deg[i]) return IkStatus::JointLimit;
  }
  if (std::abs(q[4]) < cfg_.wrist_singularity_margin_deg) return IkStatus::WristSingular;
  return IkStatus::Ok;
}

double Kinematics::jointDistance(const Joints& a, const Joints& b) noexcept {
  // Main axes move the most mass; a wrist change costs half as much.
  static constexpr double kW[6] = {1, 1, 1, 0.5, 0.5, 0.5};
  double s = 0;
  for (std::size_t i = 0; i < 6; ++i) s += kW[i] * (a[i] - b[i]) * (a[i] - b[i]);
  return s;
}

void Kinematics::inverseAll(const Pose& T_B_E, const Joints& ref, std::array<IkBranch, kBranches>& out) const noexcept {
  for (auto& b : out) b = IkBranch{};
  if (!allFinite(T_B_E)) {
    for (auto& b : out) b.status = IkStatus::NotFinite;
    return;
  }
  const Pose T = T_root_B_ * T_B_E;
  const Matrix3d rw = T.linear() * ry(-kPi / 2);
  const Vector3d w = T.translation() - cfg_.flange_m * rw.col(0);
  const double c2 = cfg_.upper_arm_m;
  const double L = std::hypot(cfg_.forearm_m, cfg_.elbow_offset_m);
  const double psi = std::atan2(cfg_.elbow_offset_m, cfg_.forearm_m);
  const double rho = std::hypot(w.x(), w.y());
  const double t1_front = rho < 1e-9 ? kSign[0] * deg2rad(ref[0]) : std::atan2(w.y(), w.x());
  int k = 0;
  for (int shoulder = 0; shoulder < 2; ++shoulder) {
    const double t1 = t1_front + (shoulder ? kPi : 0.0);
    const double r = std::cos(t1) * w.x() + std::sin(t1) * w.y();
    const double dx = r - cfg_.shoulder_offset_m;
    const double dz = w.z() - cfg_.shoulder_height_m;
    const double d = std::hypot(dx, dz);
    const bool reachable = d <= c2 + L - cfg_.reach_margin_m && d >= std::abs(c2 - L) + cfg_.reach_margin_m;
    const double cg = std::clamp((d * d - c2 * c2 - L * L) / (2 * c2 * L), -1.0, 1.0);
    for (int elbow = 0; elbow < 2; ++elbow) {
      const double g = (elbow ? -1.0 : 1.0) * std::acos(cg);
      const double t3 = psi + g;
      // Angles grow downwards about +y: the direction of (dx, dz) is atan2(-dz, dx).
      const double t2 = std::atan2(-dz, dx) - std::atan2(L * std::sin(g), c2 + L * std::cos(g));
      const Matrix3d m = (rz(t1) * ry(t2 + t3)).transpose() * rw;  // = Rx(t4) Ry(t5) Rx(t6)
      const double b = std::acos(std::clamp(m(0, 0), -1.0, 1.0));
      for (int flip = 0; flip < 2; ++flip, ++k) {
        double t4, t5, t6;
        if (std::sin(b) < 1e-9) {
          t4 = kSign[3] * deg2rad(ref[3]);
          t5 = m(0, 0) > 0 ? 0.0 : kPi;
          // Only t4 + t6 (t5 = 0) or t6 - t4 (t5 = pi) is defined.
          t6 = m(0, 0) > 0 ? std::atan2(m(2, 1), m(1, 1)) - t4 : std::atan2(-m(2, 1), m(1, 1)) + t4;
        } else {
          t4 = std::atan2(m(1, 0), -m(2, 0));
          t5 = b;
          t6 = std::atan2(m(0, 1), m(0, 2));
          if (flip) {
            t4 += kPi;
            t5 = -b;
            t6 += kPi;
          }
        }
        const double t[6] = {t1, t2, t3, t4, t5, t6};
        IkBranch& br = out[static_cast<std::size_t>(k)];
        for (std::size_t i = 0; i < 6; ++i) {
          double q = wrap180(kSign[i] * rad2deg(t[i]));
          // Joints that turn through more than a revolution: the turn nearest the reference.
          double best = q;
          bool best_in = q >= cfg_.min_deg[i] && q <= cfg_.max_deg[i];
          for (double turn : {-360.0, 360.0}) {
            const double c = q + turn;
            const bool in = c >= cfg_.min_deg[i] && c <= cfg_.max_deg[i];
            if ((in && !best_in) || (in == best_in && std::abs(c - ref[i]) < std::abs(best - ref[i]))) {
              best = c;
              best_in = in;
            }
          }
          br.q[i] = best;
        }
        br.status = reachable ? check(br.q) : IkStatus::OutOfReach;
      }
    }
  }
}

IkStatus Kinematics::inverse(const Pose& T_B_E, const Joints& ref, Joints& out) const noexcept {
  std::array<IkBranch, kBranches> all;
  inverseAll(T_B_E, ref, all);
  int best = -1;
  double best_d = 0;
  IkStatus why = IkStatus::OutOfReach;
  for (int i = 0; i < kBranches; ++i) {
    const IkBranch& b = all[static_cast<std::size_t>(i)];
    if (b.status == IkStatus::Ok) {
      const double d = jointDistance(b.q, ref);
      if (best < 0 || d < best_d) {
        best = i;
        best_d = d;
      }
    } else if (b.status == IkStatus::NotFinite) {
      why = IkStatus::NotFinite;
    } else if (why != IkStatus::NotFinite) {
      // Report the closest miss: singular beats limit beats reach.
      if (b.status == IkStatus::WristSingular || (b.status == IkStatus::JointLimit && why == IkStatus::OutOfReach))
        why = b.status;
    }
  }
  if (best < 0) return why;
  out = all[static_cast<std::size_t>(best)].q;
  return IkStatus::Ok;
}

}  // namespace cell::rsi

#include "calibration/laser_calibration.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

namespace cell::calib {

Eigen::Vector3d logRotation(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d expRotation(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

std::vector<SphereView> planSphereViews(const Eigen::Vector3d& c_B, const Pose& T_E_L, const ViewPlanOptions& o) {
  // The laser's orientation with the flange straight down (the scan's orientation), then
  // turned the least way onto each view direction and spun about it.
  const Eigen::Matrix3d R_B_L0 = rotationFromAbc(0, 0, kPi) * T_E_L.linear();
  const Pose T_L_E = T_E_L.inverse();
  std::vector<SphereView> out;
  auto add = [&](double tilt_deg, double az_deg, double spin_deg, double line_offset) {
    const double th = deg2rad(tilt_deg), ph = deg2rad(az_deg);
    const Eigen::Vector3d v(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), -std::cos(th));
    const Eigen::Matrix3d turn = Eigen::Quaterniond::FromTwoVectors(R_B_L0.col(2), v).toRotationMatrix();
    Pose T_B_L = Pose::Identity();
    T_B_L.linear() = Eigen::AngleAxisd(deg2rad(spin_deg), v).toRotationMatrix() * turn * R_B_L0;
    // The stand-off varies from view to view: at one distance, a turn of the laser about its
    // y (x) axis would move every profile's circle as a shift along its x (y) does.
    const double f[3] = {1.0, 1.0 - o.standoff_spread, 1.0 + o.standoff_spread};
    // The sphere off the line's middle: a turn about the laser's own z moves its points along
    // the sweep by the turn times their distance from the middle.
    const Eigen::Vector3d s = c_B - v * o.standoff_m * f[out.size() % 3] - T_B_L.linear().col(0) * line_offset;
    const Eigen::Vector3d y = T_B_L.linear().col(1);
    SphereView w;
    T_B_L.translation() = s - y * o.sweep_half_m;
    w.start = T_B_L * T_L_E;
    T_B_L.translation() = s + y * o.sweep_half_m;
    w.end = T_B_L * T_L_E;
    w.tilt_deg = tilt_deg;
    w.azimuth_deg = az_deg;
    w.spin_deg = spin_deg;
    out.push_back(w);
  };
  for (double spin : {0.0, 60.0, 120.0}) add(0, 0, spin, 0.0);
  if (o.max_tilt_deg > 0) {
    for (double tilt : {o.max_tilt_deg / 2, o.max_tilt_deg}) {
      for (int k = 0; k < o.azimuths; ++k) {
        const double az = 360.0 * k / o.azimuths + (tilt < o.max_tilt_deg ? 180.0 / o.azimuths : 0.0);
        add(tilt, az, 0.0, k % 2 ? o.line_offset_m : -o.line_offset_m);
        add(tilt, az, 90.0, k % 2 ? -o.line_offset_m : o.line_offset_m);
      }
    }
  }
  return out;
}

std::vector<SphereObservation> predictSphereObservations(const std::vector<SphereView>& views, const Pose& T_E_L,
                                                         const Eigen::Vector3d& c_B, double radius, const LineGeometry& g,
                                                         int profiles, int beam_step, double noise_m, Rng* rng) {
  std::vector<SphereObservation> out;
  const double half = deg2rad(g.fan_angle_deg) / 2;
  for (std::size_t k = 0; k < views.size(); ++k) {
    for (int p = 0; p < profiles; ++p) {
      const Pose T_B_E = interpolate(views[k].start, views[k].end, profiles > 1 ? double(p) / (profiles - 1) : 0.5);
      const Pose T_B_L = T_B_E * T_E_L;
      const Eigen::Vector3d oc = T_B_L.translation() - c_B;
      for (int i = 0; i < g.points; i += std::max(1, beam_step)) {
        const double th = -half + 2 * half * i / std::max(1, g.points - 1);
        const Eigen::Vector3d d_L(std::sin(th), 0, std::cos(th));
        const Eigen::Vector3d d = T_B_L.linear() * d_L;
        const double b = oc.dot(d), disc = b * b - (oc.squaredNorm() - radius * radius);
        if (disc < 0) continue;
        double t = -b - std::sqrt(disc);
        if (t <= 0 || t * d_L.z() < g.z_min_m || t * d_L.z() > g.z_max_m) continue;
        if (noise_m > 0 && rng) t += rng->normal(0.0, noise_m);
        out.push_back({T_B_E, t * d_L, static_cast<int>(k)});
      }
    }
  }
  return out;
}

namespace {

using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat9 = Eigen::Matrix<double, 9, 9>;

struct Params {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t{0, 0, 0};
  Eigen::Vector3d c{0, 0, 0};
  Params step(const Vec9& d) const {
    Params p;
    p.R = expRotation(d.head<3>()) * R;
    p.t = t + d.segment<3>(3);
    p.c = c + d.tail<3>();
    return p;
  }
};

/// Residual (distance to the sphere), its Jacobian row and the unit direction from the centre.
double residual(const SphereObservation& o, const Params& x, double radius, Vec9* J, Eigen::Vector3d* u_out) {
  const Eigen::Matrix3d& RB = o.T_B_E.linear();
  const Eigen::Vector3d q = x.R * o.p_L;
  const Eigen::Vector3d w = RB * (q + x.t) + o.T_B_E.translation() - x.c;
  const double n = w.norm();
  const Eigen::Vector3d u = n > 1e-12 ? Eigen::Vector3d(w / n) : Eigen::Vector3d::UnitZ();
  if (J) {
    const Eigen::Vector3d a = RB.transpose() * u;
    J->head<3>() = q.cross(a);
    J->segment<3>(3) = a;
    J->tail<3>() = -u;
  }
  if (u_out) *u_out = u;
  return n - radius;
}

double robustScale(std::vector<double> r) {
  if (r.empty()) return 0;
  for (double& v : r) v = std::abs(v);
  const auto mid = r.begin() + static_cast<std::ptrdiff_t>(r.size() / 2);
  std::nth_element(r.begin(), mid, r.end());
  return 1.4826 * *mid;
}

const char* kParamNames[9] = {"laser rotation about E x", "laser rotation about E y", "laser rotation about E z",
                              "laser x translation",      "laser y translation",      "laser z translation",
                              "sphere centre x",          "sphere centre y",          "sphere centre z"};

Conditioning conditioningOf(const Mat9& H) {
  Conditioning c;
  const Vec9 d = H.diagonal();
  if (!(d.minCoeff() > 0)) {
    for (int i = 0; i < 9; ++i)
      if (!(d[i] > 0)) c.weakest = kParamNames[i];
    c.condition = std::numeric_limits<double>::infinity();
    return c;
  }
  const Vec9 s = d.cwiseSqrt().cwiseInverse();
  const Mat9 N = s.asDiagonal() * H * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Mat9> es(N);
  const double lo = es.eigenvalues()[0], hi = es.eigenvalues()[8];
  c.condition = lo > 0 ? hi / lo : std::numeric_limits<double>::infinity();
  int k = 0;
  es.eigenvectors().col(0).cwiseAbs().maxCoeff(&k);
  c.weakest = kParamNames[k];
  return c;
}

/// The weighted Gauss-Newton system at x over the selected observations.
double buildSystem(const std::vector<SphereObservation>& obs, const std::vector<std::size_t>& sel, const std::vector<double>& w,
                   const Params& x, double radius, Mat9& H, Vec9& g) {
  H.setZero();
  g.setZero();
  double cost = 0;
  Vec9 J;
  for (std::size_t k = 0; k < sel.size(); ++k) {
    const double r = residual(obs[sel[k]], x, radius, &J, nullptr);
    const double wk = w.empty() ? 1.0 : w[k];
    H.selfadjointView<Eigen::Lower>().rankUpdate(J, wk);
    g += wk * r * J;
    cost += wk * r * r;
  }
  H = H.selfadjointView<Eigen::Lower>();
  return cost;
}

double costOf(const std::vector<SphereObservation>& obs, const std::vector<std::size_t>& sel, const std::vector<double>& w,
              const Params& x, double radius) {
  double cost = 0;
  for (std::size_t k = 0; k < sel.size(); ++k) {
    const double r = residual(obs[sel[k]], x, radius, nullptr, nullptr);
    cost += (w.empty() ? 1.0 : w[k]) * r * r;
  }
  return cost;
}

/// Levenberg-Marquardt with fixed weights; returns the iterations taken (negative: no convergence).
int levenbergMarquardt(const std::vector<SphereObservation>& obs, const std::vector<std::size_t>& sel, const std::vector<double>& w,
                       double radius, int max_it, Params& x) {
  double lambda = 1e-3;
  Mat9 H;
  Vec9 g;
  double cost = buildSystem(obs, sel, w, x, radius, H, g);
  for (int it = 1; it <= max_it; ++it) {
    bool accepted = false;
    for (int tries = 0; tries < 12 && !accepted; ++tries) {
      Mat9 A = H;
      A.diagonal() += lambda * H.diagonal().cwiseMax(1e-12);
      const Vec9 d = A.ldlt().solve(-g);
      if (!d.allFinite()) return -it;
      const Params y = x.step(d);
      const double c = costOf(obs, sel, w, y, radius);
      if (c <= cost) {
        x = y;
        lambda = std::max(1e-9, lambda / 3);
        accepted = true;
        const bool small = d.head<3>().norm() < 1e-10 && d.segment<6>(3).norm() < 1e-10;
        if (small || cost - c <= 1e-14 * cost) return it;
        cost = buildSystem(obs, sel, w, x, radius, H, g);
      } else {
        lambda *= 4;
      }
    }
    if (!accepted) return it;  // no step lowers the cost: at the minimum within rounding
  }
  return -max_it;
}

}  // namespace

Conditioning sphereConditioning(const std::vector<SphereObservation>& obs, const Pose& T_E_L, const Eigen::Vector3d& c_B) {
  Params x;
  x.R = T_E_L.linear();
  x.t = T_E_L.translation();
  x.c = c_B;
  std::vector<std::size_t> all(obs.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
  Mat9 H;
  Vec9 g;
  // The radius does not change the Jacobian's rows: any value will do.
  buildSystem(obs, all, {}, x, 0.0, H, g);
  return conditioningOf(H);
}

LaserCalibration solveLaserSphere(const std::vector<SphereObservation>& all, const Pose& T_E_L0, const Eigen::Vector3d& c0,
                                  const SolveOptions& o) {
  LaserCalibration out;
  if (!T_E_L0.matrix().allFinite() || !c0.allFinite() || !(o.radius_m > 0)) {
    out.reason = "the start (T_E_L, the sphere's centre or radius) is not a number";
    return out;
  }
  // A point or a pose that is not a number is no measurement.
  std::vector<SphereObservation> obs;
  obs.reserve(all.size());
  for (const auto& ob : all)
    if (ob.p_L.allFinite() && ob.T_B_E.matrix().allFinite()) obs.push_back(ob);
  out.points = static_cast<int>(obs.size());
  std::set<int> sweeps;
  for (const auto& ob : obs) sweeps.insert(ob.sweep);
  out.sweeps = static_cast<int>(sweeps.size());
  if (obs.size() < 100) {
    out.reason = "too few sphere points (" + std::to_string(obs.size()) + ", need 100)";
    return out;
  }
  Params x;
  x.R = T_E_L0.linear();
  x.t = T_E_L0.translation();
  x.c = c0;
  std::vector<std::size_t> sel(obs.size());
  for (std::size_t i = 0; i < sel.size(); ++i) sel[i] = i;
  {
    Mat9 H;
    Vec9 g;
    buildSystem(obs, sel, {}, x, o.radius_m, H, g);
    const Conditioning c = conditioningOf(H);
    out.condition = c.condition;
    if (!(c.condition <= o.max_condition)) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "the views do not determine the laser's frame: condition %.3g (limit %.3g), weakest: %s",
                    c.condition, o.max_condition, c.weakest.c_str());
      out.reason = buf;
      return out;
    }
  }
  // Robust start: Huber weights from the residuals' robust scale, a few rounds.
  std::vector<double> r(obs.size()), w(obs.size(), 1.0);
  int iterations = 0;
  for (int round = 0; round < 6; ++round) {
    for (std::size_t i = 0; i < obs.size(); ++i) r[i] = residual(obs[i], x, o.radius_m, nullptr, nullptr);
    const double s = std::max(1e-7, robustScale(r));
    for (std::size_t i = 0; i < obs.size(); ++i) w[i] = std::min(1.0, 1.5 * s / std::max(1e-15, std::abs(r[i])));
    iterations += std::abs(levenbergMarquardt(obs, sel, w, o.radius_m, 15, x));
  }
  // The inliers, then the plain least-squares solution on them.
  for (std::size_t i = 0; i < obs.size(); ++i) r[i] = residual(obs[i], x, o.radius_m, nullptr, nullptr);
  const double s = std::max(1e-7, robustScale(r));
  sel.clear();
  for (std::size_t i = 0; i < obs.size(); ++i)
    if (std::abs(r[i]) <= o.reject_sigmas * s) sel.push_back(i);
  out.inliers = static_cast<int>(sel.size());
  if (sel.size() < 100) {
    out.reason = "too few points on the sphere after outlier rejection (" + std::to_string(sel.size()) + ")";
    return out;
  }
  const int it = levenbergMarquardt(obs, sel, {}, o.radius_m, o.max_iterations, x);
  out.iterations = iterations + std::abs(it);
  if (it < 0) {
    out.reason = "the solution did not converge in " + std::to_string(o.max_iterations) + " iterations";
    return out;
  }
  // Covariance: the range noise from the residuals, and the robot's position error, one per
  // sweep, carried through the same Jacobian.
  Mat9 H = Mat9::Zero();
  std::vector<Eigen::Matrix<double, 9, 3>> G;
  std::vector<int> ids(sweeps.begin(), sweeps.end());
  G.assign(ids.size(), Eigen::Matrix<double, 9, 3>::Zero());
  double ss = 0;
  Vec9 J;
  Eigen::Vector3d u;
  for (std::size_t i : sel) {
    const double ri = residual(obs[i], x, o.radius_m, &J, &u);
    ss += ri * ri;
    H.selfadjointView<Eigen::Lower>().rankUpdate(J);
    const auto k = static_cast<std::size_t>(std::lower_bound(ids.begin(), ids.end(), obs[i].sweep) - ids.begin());
    G[k] += J * u.transpose();
  }
  H = H.selfadjointView<Eigen::Lower>();
  const double sigma2 = ss / static_cast<double>(sel.size() - 9);
  out.rms_m = std::sqrt(ss / static_cast<double>(sel.size()));
  const Conditioning c = conditioningOf(H);
  out.condition = c.condition;
  if (!(c.condition <= o.max_condition)) {
    out.reason = "the sphere's points do not determine the laser's frame (condition " + std::to_string(c.condition) +
                 "), weakest: " + c.weakest;
    return out;
  }
  Mat9 M = sigma2 * H;
  for (const auto& Gk : G) M += o.repeatability_m * o.repeatability_m * Gk * Gk.transpose();
  const Mat9 Hi = H.ldlt().solve(Mat9::Identity());
  out.covariance = Hi * M * Hi;
  out.T_E_L = Pose::Identity();
  out.T_E_L.linear() = x.R;
  out.T_E_L.translation() = x.t;
  out.centre_B = x.c;
  out.ok = out.covariance.allFinite();
  if (!out.ok) out.reason = "the covariance is not finite";
  return out;
}

std::vector<std::size_t> sphereInliers(const std::vector<SphereObservation>& obs, const Pose& T_E_L, const Eigen::Vector3d& c_B,
                                       double radius, double search_m, double band_m, Eigen::Vector3d* centre) {
  std::vector<Eigen::Vector3d> p;
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const Eigen::Vector3d b = obs[i].T_B_E * (T_E_L * obs[i].p_L);
    if ((b - c_B).norm() <= search_m) {
      p.push_back(b);
      idx.push_back(i);
    }
  }
  if (p.size() < 4) return {};
  Rng rng(0x5EEDull + p.size());
  // Hypotheses are scored in a narrow band: a wide one would let a sphere that touches a flat
  // face (the post, a wall) collect a disc of it.
  const double score_band = std::min(band_m, std::max(0.0006, 0.3 * band_m));
  auto count = [&](const Eigen::Vector3d& c) {
    std::size_t n = 0;
    for (const auto& q : p) n += std::abs((q - c).norm() - radius) <= score_band;
    return n;
  };
  Eigen::Vector3d best = c_B;
  std::size_t best_n = 0;
  const int n = static_cast<int>(p.size());
  for (int it = 0; it < 400; ++it) {
    // A sphere through four points: |q - c|^2 equal for all four gives three linear equations.
    const Eigen::Vector3d& a = p[static_cast<std::size_t>(rng.integer(0, n - 1))];
    Eigen::Matrix3d A;
    Eigen::Vector3d rhs;
    for (int r = 0; r < 3; ++r) {
      const Eigen::Vector3d& q = p[static_cast<std::size_t>(rng.integer(0, n - 1))];
      A.row(r) = 2 * (q - a).transpose();
      rhs[r] = q.squaredNorm() - a.squaredNorm();
    }
    if (std::abs(A.determinant()) < 1e-15) continue;
    const Eigen::Vector3d c = A.partialPivLu().solve(rhs);
    if (!c.allFinite() || std::abs((a - c).norm() - radius) > 0.2 * radius) continue;
    const std::size_t k = count(c);
    if (k > best_n) {
      best_n = k;
      best = c;
    }
  }
  if (best_n < 4) return {};
  // Refine the centre on the inliers with the known radius (Gauss-Newton), then select again.
  for (int round = 0; round < 2; ++round) {
    for (int it = 0; it < 10; ++it) {
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      for (const auto& q : p) {
        const Eigen::Vector3d d = q - best;
        const double len = d.norm();
        const double r = len - radius;
        if (std::abs(r) > band_m || len < 1e-12) continue;
        const Eigen::Vector3d J = -d / len;
        H += J * J.transpose();
        g += J * r;
      }
      const Eigen::Vector3d step = H.ldlt().solve(-g);
      if (!step.allFinite()) break;
      best += step;
      if (step.norm() < 1e-10) break;
    }
  }
  std::vector<std::size_t> out;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (std::abs((p[i] - best).norm() - radius) <= band_m) out.push_back(idx[i]);
  if (centre) *centre = best;
  return out;
}

}  // namespace cell::calib

// RANSAC and MSAC cylinder estimation without prior knowledge of the radius.
//
// Minimal sample: two points with normals. The axis direction is n1 x n2; projected onto the
// plane perpendicular to it, both normal lines pass through the axis, so their intersection
// gives the axis point and the distances give the radius. Inliers need a metric residual
// |distance to axis - r| below a threshold in metres AND a normal within an angle of the
// radial direction (two separate tests: no mixing of metres and radians). RANSAC maximises
// the inlier count; MSAC minimises the truncated quadratic cost sum(min(e^2, t^2)) with
// e = residual for points passing the normal test and e = t otherwise. The iteration count
// adapts: N = log(1 - confidence) / log(1 - w^2) with w the best inlier ratio. Local
// optimisation: Gauss-Newton (with damping) on the geometric residual of the inliers, then
// the inliers are re-selected, twice.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <random>

#include "common/geometry.h"
#include "perception/cylinder.h"

namespace cell::perception {
namespace {

struct Model {
  Eigen::Vector3d c;  // a point on the axis
  Eigen::Vector3d a;  // unit axis
  double r = 0;
};

bool modelFromSample(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1, const Eigen::Vector3d& p2,
                     const Eigen::Vector3d& n2, Model& m) {
  Eigen::Vector3d a = n1.cross(n2);
  const double s = a.norm();
  if (s < 0.02) return false;  // near-parallel normals: the axis is undetermined
  a /= s;
  // Lines p_i + t_i n_i' in the plane perpendicular to a (n_i' = projected normals).
  const Eigen::Vector3d m1 = (n1 - n1.dot(a) * a).normalized();
  const Eigen::Vector3d m2 = (n2 - n2.dot(a) * a).normalized();
  const Eigen::Vector3d d = (p2 - p1) - (p2 - p1).dot(a) * a;
  // Solve t1 m1 - t2 m2 = d in least squares (2 unknowns).
  const double a11 = 1.0, a12 = -m1.dot(m2), a22 = 1.0;
  const double b1 = m1.dot(d), b2 = -m2.dot(d);
  const double det = a11 * a22 - a12 * a12;
  if (std::abs(det) < 1e-9) return false;
  const double t1 = (b1 * a22 - a12 * b2) / det;
  const double t2 = (a11 * b2 - a12 * b1) / det;
  // Outward normals: the axis lies behind both points (t < 0).
  if (t1 >= 0 || t2 >= 0) return false;
  m.a = a;
  m.c = p1 + t1 * m1;
  m.r = 0.5 * (-t1 - t2);
  return true;
}

struct Scorer {
  const Cloud& patch;
  double t;        // metric threshold
  double cos_max;  // normal test
  // Returns the MSAC cost and the inlier count.
  std::pair<double, int> score(const Model& m, double give_up_cost) const {
    double cost = 0;
    int inl = 0;
    const double t2 = t * t;
    for (std::size_t i = 0; i < patch.size(); ++i) {
      const Eigen::Vector3d w = patch.xyz[i].cast<double>() - m.c;
      const Eigen::Vector3d radial = w - w.dot(m.a) * m.a;
      const double rho = radial.norm();
      const double e = rho - m.r;
      if (std::abs(e) < t && rho > 1e-12 && patch.normals[i].cast<double>().dot(radial) >= cos_max * rho) {
        cost += e * e;
        ++inl;
      } else {
        cost += t2;
      }
      if (cost > give_up_cost) break;
    }
    return {cost, inl};
  }
};

// Gauss-Newton with Levenberg damping on f_k = |(p_k - c) x a| - r over the given points.
Model refine(const Cloud& patch, const std::vector<int>& idx, Model m) {
  if (idx.size() < 6) return m;
  double lambda = 1e-6;
  auto cost_of = [&](const Model& mm) {
    double s = 0;
    for (int k : idx) {
      const Eigen::Vector3d w = patch.xyz[k].cast<double>() - mm.c;
      const double e = (w - w.dot(mm.a) * mm.a).norm() - mm.r;
      s += e * e;
    }
    return s;
  };
  double cost = cost_of(m);
  for (int it = 0; it < 15; ++it) {
    // Tangent basis of the axis.
    Eigen::Vector3d u1 = m.a.unitOrthogonal();
    Eigen::Vector3d u2 = m.a.cross(u1);
    Eigen::Matrix<double, 5, 5> H = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 1> g = Eigen::Matrix<double, 5, 1>::Zero();
    for (int k : idx) {
      const Eigen::Vector3d w = patch.xyz[k].cast<double>() - m.c;
      const double wa = w.dot(m.a);
      const Eigen::Vector3d d = w - wa * m.a;
      const double rho = d.norm();
      if (rho < 1e-12) continue;
      const Eigen::Vector3d e = d / rho;
      Eigen::Matrix<double, 5, 1> J;
      J << -e.dot(u1), -e.dot(u2), -wa * e.dot(u1), -wa * e.dot(u2), -1.0;
      const double f = rho - m.r;
      H.noalias() += J * J.transpose();
      g.noalias() += J * f;
    }
    bool improved = false;
    for (int tries = 0; tries < 6 && !improved; ++tries) {
      Eigen::Matrix<double, 5, 5> Hd = H;
      Hd.diagonal() *= (1.0 + lambda);
      const Eigen::Matrix<double, 5, 1> dx = -Hd.ldlt().solve(g);
      Model cand;
      cand.c = m.c + dx(0) * u1 + dx(1) * u2;
      cand.a = (m.a + dx(2) * u1 + dx(3) * u2).normalized();
      cand.r = m.r + dx(4);
      const double c2 = cost_of(cand);
      if (c2 < cost) {
        const double rel = (cost - c2) / std::max(cost, 1e-30);
        m = cand;
        cost = c2;
        lambda = std::max(1e-9, lambda * 0.3);
        improved = true;
        if (rel < 1e-10) return m;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  return m;
}

class SampleConsensusCylinder final : public CylinderEstimator {
 public:
  SampleConsensusCylinder(const EstimatorConfig& cfg, bool msac) : cfg_(cfg), msac_(msac) {}
  const char* name() const override { return msac_ ? "msac" : "ransac"; }

  std::optional<CylinderFit> fit(const Cloud& patch) const override {
    const std::size_t n = patch.size();
    if (n < 6 || patch.normals.size() != n) return std::nullopt;
    std::mt19937_64 rng(cfg_.seed);
    std::uniform_int_distribution<std::size_t> pick(0, n - 1);
    const Scorer scorer{patch, cfg_.inlier_m, std::cos(deg2rad(cfg_.normal_deg))};
    Model best;
    double best_cost = std::numeric_limits<double>::infinity();
    int best_inl = 0;
    long needed = cfg_.max_iterations;
    int it = 0;
    for (; it < cfg_.max_iterations && it < needed; ++it) {
      const std::size_t i = pick(rng);
      std::size_t j = pick(rng);
      if (i == j) continue;
      Model m;
      if (!modelFromSample(patch.xyz[i].cast<double>(), patch.normals[i].cast<double>(),
                           patch.xyz[j].cast<double>(), patch.normals[j].cast<double>(), m))
        continue;
      if (m.r < cfg_.min_radius_m || m.r > cfg_.max_radius_m) continue;
      const auto [cost, inl] = scorer.score(m, msac_ ? best_cost : std::numeric_limits<double>::infinity());
      const bool better = msac_ ? cost < best_cost : inl > best_inl;
      if (!better) continue;
      best = m;
      best_cost = cost;
      best_inl = inl;
      const double w = static_cast<double>(inl) / static_cast<double>(n);
      const double denom = std::log(std::max(1e-12, 1.0 - w * w));
      needed = denom < 0 ? static_cast<long>(std::ceil(std::log(1.0 - cfg_.confidence) / denom)) : needed;
      needed = std::max<long>(needed, 8);
    }
    if (best_inl < 6) return std::nullopt;
    // Local optimisation: refine on the inliers, re-select, refine again.
    std::vector<int> inl = cylinderInliers(patch, best.c, best.a, best.r, cfg_.inlier_m, cfg_.normal_deg);
    for (int round = 0; round < 3 && inl.size() >= 6; ++round) {
      best = refine(patch, inl, best);
      inl = cylinderInliers(patch, best.c, best.a, best.r, cfg_.inlier_m, cfg_.normal_deg);
    }
    if (inl.size() < 6 || best.r < cfg_.min_radius_m || best.r > cfg_.max_radius_m) return std::nullopt;
    CylinderFit f;
    f.axis = best.a;
    f.axis_point = best.c;
    f.radius = best.r;
    f.inliers = std::move(inl);
    f.iterations = it;
    finishFit(patch, f);
    return f;
  }

 private:
  EstimatorConfig cfg_;
  bool msac_;
};

}  // namespace

std::vector<int> cylinderInliers(const Cloud& patch, const Eigen::Vector3d& point, const Eigen::Vector3d& axis,
                                 double radius, double inlier_m, double normal_deg) {
  std::vector<int> out;
  const double cos_max = std::cos(deg2rad(normal_deg));
  const bool have_normals = patch.normals.size() == patch.size();
  for (std::size_t i = 0; i < patch.size(); ++i) {
    const Eigen::Vector3d w = patch.xyz[i].cast<double>() - point;
    const Eigen::Vector3d radial = w - w.dot(axis) * axis;
    const double rho = radial.norm();
    if (std::abs(rho - radius) >= inlier_m || rho < 1e-12) continue;
    if (have_normals && patch.normals[i].cast<double>().dot(radial) < cos_max * rho) continue;
    out.push_back(static_cast<int>(i));
  }
  return out;
}

void finishFit(const Cloud& patch, CylinderFit& f) {
  f.axis.normalize();
  if (f.inliers.empty()) return;
  // The model is an infinite cylinder: stray points on its extension beyond the object's ends
  // pass the inlier test. The object is the largest run of inliers along the axis without a
  // gap wider than kGap; the extent and the centroid come from that run only.
  constexpr double kGap = 0.004;  // [m]
  std::vector<std::pair<double, int>> along;
  along.reserve(f.inliers.size());
  for (int k : f.inliers) along.emplace_back((patch.xyz[k].cast<double>() - f.axis_point).dot(f.axis), k);
  std::sort(along.begin(), along.end());
  std::size_t best_begin = 0, best_end = 0;
  for (std::size_t b = 0; b < along.size();) {
    std::size_t e = b + 1;
    while (e < along.size() && along[e].first - along[e - 1].first <= kGap) ++e;
    if (e - b > best_end - best_begin) {
      best_begin = b;
      best_end = e;
    }
    b = e;
  }
  // Trim sparse tails: bins along the run; the object is the longest stretch of bins holding
  // at least a quarter of the median bin count. Bins are at least 1 mm and twice the widest
  // gap inside the central 80 % of the run, so that voxel rows never leave empty bins.
  {
    const std::size_t n_core = best_end - best_begin;
    double core_gap = 0;
    for (std::size_t i = best_begin + n_core / 10 + 1; i < best_begin + (9 * n_core) / 10; ++i)
      core_gap = std::max(core_gap, along[i].first - along[i - 1].first);
    const double kBin = std::max(0.001, 2.0 * core_gap);
    const double t0 = along[best_begin].first;
    const int nbins = static_cast<int>((along[best_end - 1].first - t0) / kBin) + 1;
    std::vector<int> counts(static_cast<std::size_t>(nbins), 0);
    for (std::size_t i = best_begin; i < best_end; ++i)
      ++counts[static_cast<std::size_t>((along[i].first - t0) / kBin)];
    std::vector<int> sorted_counts = counts;
    std::nth_element(sorted_counts.begin(), sorted_counts.begin() + nbins / 2, sorted_counts.end());
    const int thr = std::max(1, sorted_counts[static_cast<std::size_t>(nbins / 2)] / 4);
    int run_b = 0, run_e = 0;
    for (int b = 0; b < nbins;) {
      if (counts[static_cast<std::size_t>(b)] < thr) {
        ++b;
        continue;
      }
      int e = b;
      while (e < nbins && counts[static_cast<std::size_t>(e)] >= thr) ++e;
      if (e - b > run_e - run_b) {
        run_b = b;
        run_e = e;
      }
      b = e;
    }
    const double lo = t0 + run_b * kBin - 1e-12;
    const double hi = t0 + run_e * kBin + 1e-12;
    std::size_t nb = best_begin, ne = best_end;
    while (nb < best_end && along[nb].first < lo) ++nb;
    while (ne > nb && along[ne - 1].first > hi) --ne;
    if (ne > nb) {
      best_begin = nb;
      best_end = ne;
    }
  }
  std::vector<int> kept;
  kept.reserve(best_end - best_begin);
  Eigen::Vector3d radial_sum = Eigen::Vector3d::Zero();
  for (std::size_t i = best_begin; i < best_end; ++i) {
    const int k = along[i].second;
    kept.push_back(k);
    const Eigen::Vector3d w = patch.xyz[k].cast<double>() - f.axis_point;
    const Eigen::Vector3d radial = w - along[i].first * f.axis;
    if (radial.norm() > 1e-12) radial_sum += radial.normalized();
  }
  // Ends from the 1 % and 99 % quantiles: a stray point at an end cannot move the middle,
  // and for points spread along the axis the quantile span is 98 % of the length.
  const std::size_t n_run = best_end - best_begin;
  const std::size_t q = n_run >= 50 ? n_run / 100 : 0;
  const double tmin = along[best_begin + q].first;
  const double tmax = along[best_end - 1 - q].first;
  std::sort(kept.begin(), kept.end());
  f.inliers = std::move(kept);
  f.length = (tmax - tmin) / (1.0 - 2.0 * static_cast<double>(q) / static_cast<double>(n_run));
  f.axis_point += 0.5 * (tmin + tmax) * f.axis;
  // The approach normal points at the middle of the visible arc: the midpoint of the 1 % and
  // 99 % quantiles of the inliers' angles about the axis (far less noisy than their mean).
  Eigen::Vector3d u = radial_sum - radial_sum.dot(f.axis) * f.axis;
  if (u.norm() < 1e-9) u = f.axis.unitOrthogonal();
  u.normalize();
  const Eigen::Vector3d v = f.axis.cross(u);
  std::vector<double> ang;
  ang.reserve(f.inliers.size());
  for (int k : f.inliers) {
    const Eigen::Vector3d w = patch.xyz[k].cast<double>() - f.axis_point;
    const Eigen::Vector3d r = w - w.dot(f.axis) * f.axis;
    if (r.norm() > 1e-12) ang.push_back(std::atan2(r.dot(v), r.dot(u)));
  }
  double mid = 0;
  if (ang.size() >= 10) {
    std::sort(ang.begin(), ang.end());
    const std::size_t lo = ang.size() / 100, hi = ang.size() - 1 - ang.size() / 100;
    mid = 0.5 * (ang[lo] + ang[hi]);
  }
  f.approach_normal = (std::cos(mid) * u + std::sin(mid) * v).normalized();
  f.centroid = f.axis_point + f.radius * f.approach_normal;
}

std::unique_ptr<CylinderEstimator> makeDeterministicEstimator(const EstimatorConfig& cfg);

std::unique_ptr<CylinderEstimator> makeEstimator(const EstimatorConfig& cfg) {
  if (cfg.method == "msac") return std::make_unique<SampleConsensusCylinder>(cfg, true);
  if (cfg.method == "ransac") return std::make_unique<SampleConsensusCylinder>(cfg, false);
  if (cfg.method == "pcl") return makePclEstimator(cfg);
  return makeDeterministicEstimator(cfg);
}

}  // namespace cell::perception

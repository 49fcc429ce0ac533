#include "perception/pipeline.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <limits>
#include <numeric>
#include <random>
#include <unordered_map>
#include <cmath>
#include <optional>

#include "common/geometry.h"
#include "perception/cylinder.h"
#include "perception/patch.h"
#include "perception/preprocess.h"
#include "perception/region_growing.h"
#include "perception/top_face.h"
#include "neighbours.h"
#include "parallel.h"
#include "raw_rims.h"

namespace cell::perception {
namespace {

class StageTimer {
 public:
  explicit StageTimer(std::vector<std::pair<std::string, double>>& out) : out_(out) {}
  void lap(const char* stage) {
    const auto now = std::chrono::steady_clock::now();
    out_.emplace_back(stage, std::chrono::duration<double, std::milli>(now - t_).count());
    t_ = now;
  }

 private:
  std::vector<std::pair<std::string, double>>& out_;
  std::chrono::steady_clock::time_point t_ = std::chrono::steady_clock::now();
};

bool kasaCircle(const std::vector<Eigen::Vector2d>& pts, const std::vector<char>& use, Eigen::Vector2d& centre, double& radius);

// Inlier ratio, visible arc, residual RMS, normals against the axis and the taper of a
// cylinder fit, and the patch's plane RMS.
FitQuality cylinderQuality(const Cloud& patch, const CylinderFit& fit, const PatchPca& pca) {
  FitQuality q;
  q.plane_rms_m = pca.plane_rms;
  if (patch.size() == 0 || fit.inliers.empty()) return q;
  q.inlier_ratio = static_cast<double>(fit.inliers.size()) / static_cast<double>(patch.size());
  // Angles about the axis, measured from the approach normal: the visible side is one arc.
  const Eigen::Vector3d u = (fit.approach_normal - fit.approach_normal.dot(fit.axis) * fit.axis).normalized();
  const Eigen::Vector3d w = fit.axis.cross(u);
  std::vector<double> ang;
  ang.reserve(fit.inliers.size());
  double ss = 0, st = 0;
  for (int k : fit.inliers) {
    const Eigen::Vector3d d = patch.xyz[static_cast<std::size_t>(k)].cast<double>() - fit.axis_point;
    const double t = d.dot(fit.axis);
    const Eigen::Vector3d radial = d - t * fit.axis;
    const double e = radial.norm() - fit.radius;
    ss += e * e;
    st += t;
    ang.push_back(std::atan2(radial.dot(w), radial.dot(u)));
  }
  const double n = static_cast<double>(fit.inliers.size());
  q.rms_m = std::sqrt(ss / n);
  // The section's radius in each half along the axis (a circle fitted to each half's points
  // across the axis): equal on a cylinder; on a cone (a bottle's shoulder, to which a cylinder
  // along its slope fits) the radius of curvature grows with the distance from its tip.
  std::vector<Eigen::Vector2d> halves[2];
  double t_sum[2] = {0, 0};
  for (int k : fit.inliers) {
    const Eigen::Vector3d d = patch.xyz[static_cast<std::size_t>(k)].cast<double>() - fit.axis_point;
    const double t = d.dot(fit.axis);
    const int h = t < st / n ? 0 : 1;
    halves[h].emplace_back(d.dot(u), d.dot(w));
    t_sum[h] += t;
  }
  double r_half[2] = {0, 0};
  bool halves_ok = true;
  for (int h = 0; h < 2 && halves_ok; ++h) {
    const std::vector<char> use(halves[h].size(), 1);
    Eigen::Vector2d c;
    halves_ok = halves[h].size() >= 10 && kasaCircle(halves[h], use, c, r_half[h]);
  }
  if (halves_ok) {
    const double apart = t_sum[1] / static_cast<double>(halves[1].size()) - t_sum[0] / static_cast<double>(halves[0].size());
    if (apart > 1e-6) q.taper = std::abs(r_half[1] - r_half[0]) / apart;
  }
  if (patch.normals.size() == patch.size()) {
    std::vector<double> dots;
    dots.reserve(fit.inliers.size());
    for (int k : fit.inliers) dots.push_back(std::abs(patch.normals[static_cast<std::size_t>(k)].cast<double>().dot(fit.axis)));
    std::nth_element(dots.begin(), dots.begin() + static_cast<std::ptrdiff_t>(dots.size() / 2), dots.end());
    q.axial_normal = dots[dots.size() / 2];
  }
  // The arc spanned by the middle 96 % of the angles (a stray inlier does not widen it).
  std::sort(ang.begin(), ang.end());
  const std::size_t lo = ang.size() / 50, hi = ang.size() - 1 - ang.size() / 50;
  q.arc_deg = rad2deg(ang[hi] - ang[lo]);
  return q;
}

// What lies around a planar patch (the points within `ring` of it in its plane): the share
// that continues its plane (within `band`), and per angular sector about the patch's centre the
// patch's outermost point and whether something higher lies beyond it (an occluder covers the
// rim there) or something lower (the surface drops away: a true edge). Neither is seen beyond
// a shadow, nor where the floor was cropped away.
constexpr int kRimSectors = 72;
struct RimSurvey {
  double coplanar_share = 0;
  Eigen::Vector3d e1{1, 0, 0}, e2{0, 1, 0};  ///< in-plane axes about pca.mean
  std::array<Eigen::Vector2d, kRimSectors> outer{};
  std::array<double, kRimSectors> outer_r{};
  std::array<bool, kRimSectors> higher{};  ///< something higher lies beyond the outer point
  /// A low step up beyond the outer point (at most `step` higher: a can's rim around its
  /// recessed lid), its outermost point, and whether something higher still lies there.
  std::array<Eigen::Vector2d, kRimSectors> step_outer{};
  std::array<double, kRimSectors> step_r{};
  std::array<bool, kRimSectors> occluded{};
  std::array<bool, kRimSectors> lower{};  ///< the surface drops away beyond the outer point (a true edge)
  double step_h_sum = 0;
  int step_n = 0;
};

int sectorOf(const Eigen::Vector2d& q, int sectors = kRimSectors) {
  const double a = std::atan2(q.y(), q.x()) + kPi;
  if (!std::isfinite(a)) return 0;
  return std::clamp(static_cast<int>(a / (2 * kPi) * sectors), 0, sectors - 1);
}

// A point that continues a face's plane faces within 30 deg of the face's normal.
const double kPlaneGoesOnCos = std::cos(deg2rad(30.0));
const Eigen::Vector3f kNoNormal = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());

RimSurvey surveyRim(const Cloud& cloud, const std::vector<int>& patch_idx, const PatchPca& pca, double band,
                    double ring, double step) {
  RimSurvey out;
  out.outer_r.fill(-1.0);
  out.step_r.fill(-1.0);
  if (patch_idx.empty()) return out;
  const Eigen::Vector3d n = pca.normal;
  out.e1 = n.unitOrthogonal();
  out.e2 = n.cross(out.e1);
  const auto inPlane = [&](const Eigen::Vector3f& p) {
    const Eigen::Vector3d d = p.cast<double>() - pca.mean;
    return std::pair{Eigen::Vector2d(d.dot(out.e1), d.dot(out.e2)), d.dot(n)};
  };
  // The patch's points on a 2-D grid of cell `ring` in its plane.
  std::unordered_map<uint64_t, std::vector<Eigen::Vector2d>> grid;
  const auto key = [&](const Eigen::Vector2d& q, int dx, int dy) {
    const auto ix = static_cast<int64_t>(std::floor(q.x() / ring)) + dx, iy = static_cast<int64_t>(std::floor(q.y() / ring)) + dy;
    return (static_cast<uint64_t>(ix + (1 << 30)) << 32) | static_cast<uint64_t>(iy + (1 << 30));
  };
  std::vector<char> in_patch(cloud.size(), 0);
  double rmax = 0;
  for (int i : patch_idx) {
    in_patch[static_cast<std::size_t>(i)] = 1;
    const Eigen::Vector2d q = inPlane(cloud.xyz[static_cast<std::size_t>(i)]).first;
    rmax = std::max(rmax, q.norm());
    grid[key(q, 0, 0)].push_back(q);
    const int k = sectorOf(q);
    if (q.norm() > out.outer_r[static_cast<std::size_t>(k)]) {
      out.outer_r[static_cast<std::size_t>(k)] = q.norm();
      out.outer[static_cast<std::size_t>(k)] = q;
    }
  }
  int coplanar = 0, other = 0;
  const double reach = rmax + ring;
  for (std::size_t j = 0; j < cloud.size(); ++j) {
    if (in_patch[j]) continue;
    const auto [q, h] = inPlane(cloud.xyz[j]);
    if (q.squaredNorm() > reach * reach) continue;
    bool near = false;
    for (int dx = -1; dx <= 1 && !near; ++dx) {
      for (int dy = -1; dy <= 1 && !near; ++dy) {
        const auto it = grid.find(key(q, dx, dy));
        if (it == grid.end()) continue;
        for (const auto& p : it->second)
          if ((p - q).squaredNorm() < ring * ring) {
            near = true;
            break;
          }
      }
    }
    if (!near) continue;
    const auto k = static_cast<std::size_t>(sectorOf(q));
    // A plane that goes on is level with the face (half the band: a voxel on an edge sinks
    // by up to a band) and faces the same way; a can's rim a few millimetres above its lid
    // does not go on its plane, nor does a neighbour's curved side that passes the face's
    // edge at its height.
    const Eigen::Vector3f& nj = j < cloud.normals.size() ? cloud.normals[j] : kNoNormal;
    const bool facing = !nj.allFinite() || std::abs(nj.cast<double>().dot(n)) >= kPlaneGoesOnCos;
    if (std::abs(h) < band / 2 && facing) {
      // Inside the patch's outline it is the face's own (a hole the region did not take: a
      // dark face's drop-outs leave voxels too rough to join), not the plane going on.
      if (q.norm() <= out.outer_r[k]) continue;
      ++coplanar;
    } else {
      ++other;
      if (h < -band / 2 && q.norm() > out.outer_r[k]) out.lower[k] = true;
      if (h > band / 2 && q.norm() > out.outer_r[k]) {
        out.higher[k] = true;
        if (h > step) {
          out.occluded[k] = true;
        } else {
          out.step_h_sum += h;
          ++out.step_n;
          if (q.norm() > out.step_r[k]) {
            out.step_r[k] = q.norm();
            out.step_outer[k] = q;
          }
        }
      }
    }
  }
  out.coplanar_share = coplanar + other > 0 ? static_cast<double>(coplanar) / (coplanar + other) : 0.0;
  return out;
}

struct RimCircle {
  Eigen::Vector2d centre{0, 0};
  double radius = 0;
  double coverage = 0;  ///< share of the sectors about the centre that hold a point on the circle
  int inliers = 0;      ///< points on it
};

// Least-squares circle x^2 + y^2 + D x + E y + F = 0 through the used points.
bool kasaCircle(const std::vector<Eigen::Vector2d>& pts, const std::vector<char>& use, Eigen::Vector2d& centre, double& radius) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d bvec = Eigen::Vector3d::Zero();
  int m = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (!use[i]) continue;
    const Eigen::Vector3d row(pts[i].x(), pts[i].y(), 1.0);
    A += row * row.transpose();
    bvec -= row * pts[i].squaredNorm();
    ++m;
  }
  if (m < 3) return false;
  const Eigen::Vector3d sol = A.ldlt().solve(bvec);
  centre = Eigen::Vector2d(-sol(0) / 2, -sol(1) / 2);
  const double r2 = centre.squaredNorm() - sol(2);
  if (!(r2 > 0) || !std::isfinite(r2)) return false;
  radius = std::sqrt(r2);
  return true;
}

// The face's circle from its rim: the outermost patch point of every sector that nothing
// higher covers (a true edge, or no data beyond: the floor is cropped away), fitted robustly
// (seeded three-point samples, the most points within `tol`; a cut chord or a stray point does
// not pull it), then by least squares on those points. `bias` is added to the radius: the
// outermost voxel centroids lie inside the true rim.
std::optional<RimCircle> fitRim(const std::vector<Eigen::Vector2d>& pts, double tol, double bias, int min_points, double sector_m = 0) {
  if (static_cast<int>(pts.size()) < min_points) return std::nullopt;
  std::mt19937_64 rng(pts.size());
  std::uniform_int_distribution<std::size_t> pick(0, pts.size() - 1);
  std::vector<char> use(pts.size(), 0), best(pts.size(), 0);
  int best_n = 0;
  for (int t = 0; t < 200; ++t) {
    const std::size_t i = pick(rng), j = pick(rng), k = pick(rng);
    if (i == j || j == k || i == k) continue;
    std::fill(use.begin(), use.end(), 0);
    use[i] = use[j] = use[k] = 1;
    Eigen::Vector2d c;
    double rad = 0;
    if (!kasaCircle(pts, use, c, rad)) continue;
    int n = 0;
    for (std::size_t q = 0; q < pts.size(); ++q) {
      use[q] = std::abs((pts[q] - c).norm() - rad) < tol;
      n += use[q];
    }
    if (n > best_n) {
      best_n = n;
      best = use;
    }
  }
  if (best_n < min_points) return std::nullopt;
  RimCircle c;
  if (!kasaCircle(pts, best, c.centre, c.radius)) return std::nullopt;
  c.radius += bias;
  c.inliers = best_n;
  // Coverage: the sectors about the fitted centre that hold a point on the circle; 72 of them,
  // or with `sector_m` sectors that long (at least 8: a small ring has fewer voxels than 72).
  const int sectors = sector_m > 0 ? std::clamp(static_cast<int>(2 * kPi * c.radius / sector_m), 8, kRimSectors) : kRimSectors;
  std::array<bool, kRimSectors> seen{};
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (best[i]) seen[static_cast<std::size_t>(sectorOf(pts[i] - c.centre, sectors))] = true;
  c.coverage = static_cast<double>(std::count(seen.begin(), seen.end(), true)) / sectors;
  return c;
}

// The rim points of a face: per sector its outermost point where nothing higher covers it. A
// face recessed inside a low rim (a low step up beyond more of its edge than is open, by no
// more than the step, nothing higher still there) is a lid: its circle is the rim's, through
// the outermost step points. A neighbour or the wall's ghosts may hide much of a can's rim:
// the steps need not go round half of it, only outnumber the open edge. Where the rim is
// hidden (a neighbour's shadow) the lid's edge has no data beyond it; only an edge where the
// surface is seen to drop away speaks against a rim all around.
std::vector<Eigen::Vector2d> rimPoints(const RimSurvey& r, bool* recessed) {
  std::vector<Eigen::Vector2d> edge, steps;
  int sectors = 0, drops = 0;
  for (std::size_t k = 0; k < static_cast<std::size_t>(kRimSectors); ++k) {
    if (r.outer_r[k] <= 0) continue;
    ++sectors;
    if (!r.higher[k]) {
      edge.push_back(r.outer[k]);
      drops += r.lower[k] ? 1 : 0;
    } else if (r.step_r[k] > 0 && !r.occluded[k]) {
      steps.push_back(r.step_outer[k]);
    }
  }
  *recessed = sectors > 0 && static_cast<int>(steps.size()) > 2 * drops && steps.size() > edge.size();
  return *recessed ? steps : edge;
}

// The flat core of a patch that is not planar as a whole: the points whose normals agree with
// the patch's plane (within step_normal_deg). A can's lid with its rim and bead, grown into
// one region, is a face when that core is most of the patch and planar by itself; a curved
// surface's core is a narrow strip and is not.
std::vector<int> flatCore(const Cloud& cloud, const std::vector<int>& patch_idx, const PatchPca& pca, const PerceptionConfig& cfg) {
  std::vector<int> core;
  if (cloud.normals.size() != cloud.size()) return core;
  const double cos_max = std::cos(deg2rad(cfg.top_face.step_normal_deg));
  for (int k : patch_idx)
    if (std::abs(cloud.normals[static_cast<std::size_t>(k)].cast<double>().dot(pca.normal)) >= cos_max) core.push_back(k);
  if (static_cast<double>(core.size()) < cfg.top_face.min_flat_core * static_cast<double>(patch_idx.size())) core.clear();
  return core;
}

// The most populated layer of a flat core along its normal: a lid merged with the rolled rim
// around it (a few millimetres higher) is two layers, neither planar together. Points within
// `layer_m` of the densest height; empty when that layer holds less than a third of the core.
std::vector<int> dominantLayer(const Cloud& cloud, const std::vector<int>& core, const PatchPca& pca, double layer_m) {
  std::vector<double> h;
  h.reserve(core.size());
  for (int k : core) h.push_back((cloud.xyz[static_cast<std::size_t>(k)].cast<double>() - pca.mean).dot(pca.normal));
  if (h.size() < 20 || !(layer_m > 0)) return {};
  const auto [lo_it, hi_it] = std::minmax_element(h.begin(), h.end());
  const double lo = *lo_it, bin = layer_m / 2;
  const auto bins = static_cast<std::size_t>(std::min(1000.0, (*hi_it - lo) / bin) + 1);
  std::vector<int> count(bins + 2, 0);
  for (double x : h) ++count[static_cast<std::size_t>((x - lo) / bin) + 1];
  std::size_t best = 1;
  int best_n = -1;
  for (std::size_t i = 1; i <= bins; ++i) {
    const int n = count[i - 1] + count[i] + count[i + 1];
    if (n > best_n) {
      best_n = n;
      best = i;
    }
  }
  const double mode = lo + (static_cast<double>(best) - 0.5) * bin;
  std::vector<int> layer;
  for (std::size_t i = 0; i < core.size(); ++i)
    if (std::abs(h[i] - mode) <= layer_m) layer.push_back(core[i]);
  if (3 * layer.size() < core.size()) return {};
  return layer;
}

// Share of a face's points within 0.35 of its radius from the centre, against that disc's
// share of the area (0.1225): an open tube's end is a ring with nothing in the middle.
double centreFill(const Cloud& patch, const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double radius) {
  if (patch.size() == 0 || radius <= 0) return 0.0;
  int in = 0;
  for (const auto& p : patch.xyz) {
    Eigen::Vector3d d = p.cast<double>() - centre;
    d -= d.dot(normal) * normal;
    in += d.norm() < 0.35 * radius ? 1 : 0;
  }
  return static_cast<double>(in) / static_cast<double>(patch.size()) / (0.35 * 0.35);
}

}  // namespace

std::optional<Detection> detectPatch(const Cloud& cloud, const std::vector<int>& region_idx, int patch_index,
                                     const PerceptionInput& in, const PerceptionConfig& cfg, const Scale& scale) {
  std::vector<int> core;
  Cloud patch = extractPatch(cloud, region_idx);
  PatchPca pca = patchPca(patch);
  // Planar: a small surface variation, or (a small face, a noisy sensor) as flat as the noise
  // lets one tell and not a strip (a narrow piece of a lying cylinder is one).
  const auto planar = [&](const PatchPca& p) {
    return isPlanar(p, cfg.planar_curvature_max) ||
           (p.plane_rms < cfg.top_face.planar_rms_per_noise * scale.noise_m && p.breadth >= 0.5 * p.length);
  };
  if (!planar(pca)) {
    core = flatCore(cloud, region_idx, pca, cfg);
    if (!core.empty()) {
      Cloud core_patch = extractPatch(cloud, core);
      const PatchPca core_pca = patchPca(core_patch);
      if (isPlanar(core_pca, cfg.planar_curvature_max)) {
        patch = std::move(core_patch);
        pca = core_pca;
      } else {
        // Two flat layers (a lid inside its rim): the densest one is the face.
        core = dominantLayer(cloud, core, core_pca, std::max(3 * scale.noise_m, 0.5 * cfg.voxel_m));
        Cloud layer_patch = extractPatch(cloud, core);
        const PatchPca layer_pca = patchPca(layer_patch);
        if (!core.empty() && isPlanar(layer_pca, cfg.planar_curvature_max)) {
          patch = std::move(layer_patch);
          pca = layer_pca;
        } else {
          core.clear();
        }
      }
    }
  }
  // A band of a face's plane: what continues it (half of it), what lies above or below.
  const double band = std::max(cfg.top_face.rim_drop_per_noise * scale.noise_m, cfg.top_face.rim_drop_per_voxel * cfg.voxel_m);
  if (!core.empty()) {
    // The face is every point of the region on the core's plane: near the face's edge the
    // normals lean towards the rim beside it (the normal radius reaches over it), and those
    // points, cut from the core, are the face's own, not a plane going on beyond it.
    std::vector<int> face;
    for (int k : region_idx)
      if (std::abs((cloud.xyz[static_cast<std::size_t>(k)].cast<double>() - pca.mean).dot(pca.normal)) < band / 2) face.push_back(k);
    if (face.size() > core.size()) {
      Cloud face_patch = extractPatch(cloud, face);
      const PatchPca face_pca = patchPca(face_patch);
      if (isPlanar(face_pca, cfg.planar_curvature_max)) {
        core = std::move(face);
        patch = std::move(face_patch);
        pca = face_pca;
      }
    }
  }
  const std::vector<int>& patch_idx = core.empty() ? region_idx : core;
  Detection d;
  d.patch = patch_index;
  if (planar(pca)) {
    // Only faces looking towards the sensor are top faces of standing objects; steeper
    // planes are the end caps of lying cylinders, which the gripper cannot reach.
    const Eigen::Vector3d to_view = (in.viewpoint.cast<double>() - pca.mean).normalized();
    if (pca.normal.dot(to_view) < std::cos(deg2rad(cfg.top_face.max_tilt_deg))) return std::nullopt;
    // A piece of a larger plane (a table, a bin floor, a big face split by noise) is no top face.
    const RimSurvey rim = surveyRim(cloud, patch_idx, pca, band, cfg.top_face.ring_per_voxel * cfg.voxel_m,
                                    cfg.top_face.recess_max_m);
    if (rim.coplanar_share > cfg.top_face.max_coplanar_ring) return std::nullopt;
    d.kind = DetectionKind::TopFace;
    d.axis = pca.normal;
    d.approach_normal = pca.normal;
    d.centroid = pca.mean;
    d.radius_m = radiusPrior(pca, cfg.top_face);
    d.patch_size_m = topFacePatchSize(pca);
    // From the laser alone: the circle through the rim where nothing covers it, taken when its
    // radius is not far from the patch-size prior (a fit to a few stray sectors is not).
    bool recessed = false;
    const auto circle = fitRim(rimPoints(rim, &recessed), cfg.top_face.rim_tolerance_per_voxel * cfg.voxel_m,
                               cfg.top_face.rim_bias_per_voxel * cfg.voxel_m, cfg.top_face.rim_min_points);
    // A face lies inside its rim: a circle through a few edges of a piece of a larger face
    // (a rough lid grown in parts) leaves part of the piece outside it.
    auto outside = [&](const Eigen::Vector3d& centre, double radius) {
      int out_n = 0;
      for (const auto& x : patch.xyz) {
        Eigen::Vector3d q = x.cast<double>() - centre;
        q -= q.dot(pca.normal) * pca.normal;
        out_n += q.norm() > radius + cfg.top_face.rim_tolerance_per_voxel * cfg.voxel_m ? 1 : 0;
      }
      return static_cast<double>(out_n) / static_cast<double>(std::max<std::size_t>(1, patch.size()));
    };
    constexpr double kMaxOutside = 0.05;
    // Whether the camera's circle is not the face's, from the laser's points about it (one
    // pass over the cloud for both tests):
    // - a face ends at its rim: a circle with the face's plane going on just beyond it, or a
    //   low step up there (a rolled rim around a recessed lid), for more than
    //   max_coplanar_ring of the points there, is an edge inside the top (a mark, the lid's
    //   edge), not its rim;
    // - something lower well inside it (a voxel and a half in, deeper than a recessed lid):
    //   the circle reaches beyond the face, onto a neighbour or the floor.
    auto notTheFace = [&](const Eigen::Vector3d& centre, double radius) {
      const double lo = radius + cfg.voxel_m, hi = radius + cfg.top_face.ring_per_voxel * cfg.voxel_m;
      const double inner = radius - 1.5 * cfg.voxel_m, deep = cfg.top_face.recess_max_m + band;
      int beyond = 0, coplanar = 0, inside = 0, lower = 0;
      for (const auto& x : cloud.xyz) {
        Eigen::Vector3d q = x.cast<double>() - centre;
        const double h = q.dot(pca.normal);
        q -= h * pca.normal;
        const double rho = q.norm();
        if (rho >= lo && rho <= hi && h >= -band) {  // below the face beyond it: the floor, a lower part
          ++beyond;
          coplanar += h >= -band / 2 && h <= cfg.top_face.recess_max_m ? 1 : 0;
        }
        if (rho < inner && h <= band) {
          ++inside;
          lower += h < -deep ? 1 : 0;
        }
      }
      return (beyond >= 10 && coplanar > cfg.top_face.max_coplanar_ring * beyond) || (lower >= 5 && lower > kMaxOutside * inside);
    };
    if (circle && circle->coverage >= cfg.top_face.rim_min_coverage &&
        std::abs(circle->radius - d.radius_m) < 0.5 * d.radius_m + 2 * cfg.voxel_m &&
        outside(pca.mean + circle->centre.x() * rim.e1 + circle->centre.y() * rim.e2, circle->radius) <= kMaxOutside) {
      d.centroid = pca.mean + circle->centre.x() * rim.e1 + circle->centre.y() * rim.e2;
      d.radius_m = circle->radius;
      d.quality.arc_deg = 360.0 * circle->coverage;
      d.radius_from_rim = true;
      d.recessed = recessed;
      if (recessed && rim.step_n > 0) d.rim_height_m = rim.step_h_sum / rim.step_n;
    }
    if (in.camera && !in.image.empty()) {
      const auto tf = detectTopFace(patch, pca, in.image, *in.camera, in.T_B_C, cfg.top_face,
                                    d.radius_from_rim ? d.radius_m : 0.0);
      if (tf && outside(tf->centroid, tf->radius_m) <= kMaxOutside && !notTheFace(tf->centroid, tf->radius_m)) {
        d.centroid = tf->centroid;
        d.radius_m = tf->radius_m;
        d.radius_from_image = true;
      }
    }
    // A plane larger than any object the estimator would accept (a table, a bin floor) is
    // no object's top face.
    if (d.radius_m > cfg.estimator.max_radius_m) return std::nullopt;
    d.inliers = static_cast<int>(patch.size());
    d.extent_along_m = pca.length;
    d.extent_across_m = pca.breadth;
    if (d.radius_from_image) {
      // The camera saw the whole face: the laser patch may be cut by the receiver's shadow,
      // the disc is not.
      d.extent_along_m = std::max(d.extent_along_m, 2 * d.radius_m);
      d.extent_across_m = std::max(d.extent_across_m, 2 * d.radius_m);
    }
  } else {
    const auto est = makeEstimator(cfg.estimator);
    const auto fit = est->fit(patch);
    if (!fit) return std::nullopt;
    d.kind = DetectionKind::Cylinder;
    d.axis = fit->axis;
    d.approach_normal = fit->approach_normal;
    d.centroid = fit->centroid;
    d.radius_m = fit->radius;
    d.length_m = fit->length;
    d.length_seen_m = fit->length;
    d.inliers = static_cast<int>(fit->inliers.size());
    // Extent across the axis: the chord of the visible arc.
    double amin = 1e9, amax = -1e9;
    const Eigen::Vector3d side = fit->axis.cross(fit->approach_normal).normalized();
    for (int k : fit->inliers) {
      const double s = (patch.xyz[k].cast<double>() - fit->axis_point).dot(side);
      amin = std::min(amin, s);
      amax = std::max(amax, s);
    }
    d.extent_along_m = fit->length;
    d.extent_across_m = amax - amin;
    d.quality = cylinderQuality(patch, *fit, pca);
  }
  d.graspable = graspable(d.extent_along_m, d.extent_across_m, cfg.graspability);
  if (!d.graspable) d.refusal = "too small for the cup";
  if (d.kind == DetectionKind::TopFace && d.graspable) {
    if (centreFill(patch, d.centroid, d.axis, d.radius_m) < cfg.top_face.min_centre_fill) {
      d.graspable = false;
      d.refusal = "a ring, no face in the middle (an open end)";
    } else if (!d.radius_from_rim && !d.radius_from_image && cfg.top_face.require_rim) {
      // Neither the rim nor the camera gave the circle: the patch's size is all there is.
      d.graspable = false;
      d.refusal = "too little of its rim seen (a neighbour or the shadow hides it)";
    }
  }
  if (d.kind == DetectionKind::Cylinder && d.graspable) {
    const QualityConfig& q = cfg.quality;
    const char* why = nullptr;
    if (d.quality.inlier_ratio < q.min_inlier_ratio) why = "few inliers";
    else if (d.quality.arc_deg < q.min_arc_deg) why = "arc too short for its radius";
    else if (d.quality.plane_rms_m < q.flat_ratio * std::max(d.quality.rms_m, scale.noise_m)) why = "flat, not a cylinder";
    else if (scale.noise_m > 0 && d.quality.rms_m > q.max_rms_per_noise * scale.noise_m) why = "residual above the noise";
    else if (d.quality.axial_normal > q.max_axial_normal) why = "normals not across the axis (a cone, not a cylinder)";
    else if (d.quality.taper > q.max_taper) why = "the radius changes along the axis (a cone, not a cylinder)";
    if (why) {
      d.graspable = false;
      d.refusal = why;
    }
  }
  if (in.scan) {
    const bool from_image = d.kind == DetectionKind::TopFace && in.camera && !in.image.empty();
    const auto u = analyticUncertainty(d.centroid, d.approach_normal, d.inliers, d.extent_across_m / std::sqrt(12.0), *in.scan,
                                       cfg.uncertainty, from_image ? &in.T_B_C : nullptr,
                                       d.kind == DetectionKind::Cylinder ? d.radius_m : 0.0, d.axis);
    d.centroid_cov = u.centroid_cov;
    d.normal_cov = u.normal_cov;
    d.has_uncertainty = true;
  }
  d.T_B_T = approachPose(d.centroid, d.approach_normal, d.kind == DetectionKind::Cylinder ? d.axis : pca.major);
  return d;
}

PerceptionConfig scaledConfig(const PerceptionConfig& base, const Scale& scale) {
  PerceptionConfig cfg = base;
  if (scale.voxel_m <= 0) return cfg;
  cfg.voxel_m = scale.voxel_m;
  cfg.normal_radius_m = scale.normal_radius_m;
  cfg.estimator.inlier_m = scale.inlier_m;
  RegionConfig& r = cfg.region_profile == "pellets" ? cfg.pellets : cfg.general;
  r.min_size = scale.region_min_size;
  return cfg;
}

namespace {

// Crop and voxelize at the configured voxel; with scale "auto", measure the cloud there and,
// when it is sparser or noisier than that voxel suits, do it again at the voxel it asks for.
Cloud preprocessAtScale(const PerceptionInput& in, const PerceptionConfig& cfg, Scale& scale) {
  // The cloud is measured in both modes (the gates and the raw rims work from its spacing and
  // noise); "fixed" only keeps the configured scales. An organized cloud's rows give the noise
  // directly; the voxels' off-plane spread is the measure for unorganized clouds (it saturates
  // once the noise nears a quarter voxel).
  const double row_noise = organizedNoise(*in.cloud, in.bin, cfg.crop);
  VoxelStats st;
  st.want_residuals = row_noise <= 0;
  Cloud all = cropAndVoxelize(*in.cloud, in.bin, cfg.crop, cfg.voxel_m, &st);
  Scale measured = measureScale(st);
  if (row_noise > 0) measured.noise_m = row_noise;
  double v = cfg.voxel_m;
  const double want = cfg.scale == "auto" ? autoVoxel(measured, cfg) : v;
  if (want > 1.2 * v) {
    v = want;
    all = cropAndVoxelize(*in.cloud, in.bin, cfg.crop, v);
  }
  scale = scalesAt(measured, v, cfg);
  return all;
}

}  // namespace

PerceptionOutput segment(const PerceptionInput& in, const PerceptionConfig& base) {
  PerceptionOutput out;
  StageTimer timer(out.timings_ms);
  Cloud all = preprocessAtScale(in, base, out.scale);
  const PerceptionConfig cfg = scaledConfig(base, out.scale);
  timer.lap("crop_voxel");
  // One set of neighbour lists serves the three neighbourhood stages. Outliers are flagged,
  // not removed, until the regions are grown; then the cloud is compacted.
  const double outlier_r = 3.0 * cfg.voxel_m, region_r = 1.8 * cfg.voxel_m;
  const auto r_all = static_cast<float>(std::max({outlier_r, cfg.normal_radius_m, region_r}));
  const NeighbourLists nb = radiusNeighbours(all.xyz, r_all);
  timer.lap("neighbours");
  const std::vector<char> keep = all.size() < 3 ? std::vector<char>(all.size(), 1) : inlierMask(nb, cfg.outliers);
  timer.lap("outliers");
  normalsFromNeighbours(all, nb, cfg.normal_radius_m, in.viewpoint, &keep);
  timer.lap("normals");
  auto patches = growRegionsFrom(all, nb, cfg.region(), region_r);
  std::vector<int> renum(all.size(), -1);
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (!keep[i]) {
      out.filtered.push_back(all.xyz[i]);
      continue;
    }
    renum[i] = static_cast<int>(out.cloud.xyz.size());
    out.cloud.xyz.push_back(all.xyz[i]);
    out.cloud.normals.push_back(all.normals[i]);
    out.cloud.curvature.push_back(all.curvature[i]);
  }
  for (auto& patch : patches)
    for (int& k : patch) k = renum[static_cast<std::size_t>(k)];
  out.patches = std::move(patches);
  timer.lap("regions");
  return out;
}

namespace {

// Up at p: the bin's vertical (a line scanner looks down on every point of the bin), else the
// direction to the viewpoint.
Eigen::Vector3d upAt(const PerceptionInput& in, const Eigen::Vector3d& p) {
  if (in.bin) return in.bin->T_B_bin.pose().linear().col(2);
  return (in.viewpoint.cast<double>() - p).normalized();
}

// One detection per object: coaxial cylinder pieces of equal radius are merged into the piece
// with the most inliers (its grasp stays; the length spans all pieces); a thinner coaxial
// piece beside a thicker one is a neck and is not graspable; a standing object's side goes
// into its top face; two top faces on one circle are one. Pieces farther apart than
// max_gap_per_radius are one object only when nothing was seen through the gap where the
// object would be (in `cloud`, seen from above): an occluder or a shadow hides it.
void mergeCoaxial(std::vector<Detection>& dets, const CoaxialConfig& cfg, const Cloud& cloud, const PerceptionInput& in,
                  double voxel) {
  const double cos_max = std::cos(deg2rad(cfg.angle_deg));
  std::vector<char> gone(dets.size(), 0);
  auto axisPoint = [](const Detection& d) { return d.centroid - d.radius_m * d.approach_normal; };
  // How far off an axis a piece of an object of `radius` may lie.
  auto offset = [&](double radius) { return std::max(cfg.min_offset_m, cfg.offset_per_radius * radius); };
  // Whether point p lies on the axis through q along `axis` (within the offset for `radius`).
  auto onAxis = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& axis, double radius) {
    const Eigen::Vector3d d = p - q;
    return (d - d.dot(axis) * axis).norm() <= offset(radius);
  };
  // Points seen below where a cylinder (axis point p, axis e, radius r) would be, between t0
  // and t1 along its axis: the line of sight through the gap met something lower. Only the
  // middle of its width is judged (near the silhouette the surface is steep); an axis along
  // the line of sight cannot be judged so and counts as seen through.
  auto seenThrough = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& e, double r, double t0, double t1) {
    const Eigen::Vector3d up = upAt(in, p + 0.5 * (t0 + t1) * e);
    Eigen::Vector3d u = up - up.dot(e) * e;
    if (!(u.norm() >= 0.5)) return true;  // cannot be judged: kept apart, as beyond max_gap_per_radius
    u.normalize();
    const Eigen::Vector3d side = e.cross(u);
    const double tol = std::max(2 * voxel, 0.3 * r);
    int through = 0, looked = 0;
    for (const auto& x : cloud.xyz) {
      const Eigen::Vector3d w = x.cast<double>() - p;
      const double t = w.dot(e);
      if (t < t0 || t > t1) continue;
      const double lat = w.dot(side);
      if (std::abs(lat) > 0.7 * r) continue;
      ++looked;
      if (w.dot(u) < std::sqrt(r * r - lat * lat) - tol) ++through;
    }
    return through >= std::max(3, looked / 10);
  };
  // Each cylinder's extent along its axis, from its axis point: grows as pieces join it.
  std::vector<std::pair<double, double>> extent(dets.size());
  for (std::size_t i = 0; i < dets.size(); ++i) extent[i] = {-dets[i].length_m / 2, dets[i].length_m / 2};
  for (std::size_t i = 0; i < dets.size(); ++i) {
    for (std::size_t j = 0; j < dets.size(); ++j) {
      if (i == j || gone[i] || gone[j]) continue;
      Detection& a = dets[i];
      Detection& b = dets[j];
      if (std::abs(a.axis.dot(b.axis)) < cos_max) continue;
      if (a.kind == DetectionKind::TopFace && b.kind == DetectionKind::Cylinder) {
        // A standing object's side and its top: one object. The top is the better grasp; the
        // side stays only when the top may not be picked. The top may be narrower than the
        // side (a standing bottle's cap above its body), not wider, and lies on the side's
        // axis beyond the side's middle.
        // A short side's axis is loose; the top's is its plane's normal: either line will do.
        if (!onAxis(a.centroid, axisPoint(b), b.axis, b.radius_m) && !onAxis(axisPoint(b), a.centroid, a.axis, b.radius_m))
          continue;
        if (a.radius_m > (1 + cfg.same_radius_ratio) * b.radius_m) continue;
        if (a.radius_m < (1 - cfg.same_radius_ratio) * b.radius_m && !((a.centroid - b.centroid).dot(a.axis) > 0)) continue;
        gone[(a.graspable || !b.graspable) ? j : i] = 1;
        continue;
      }
      if (a.kind == DetectionKind::TopFace && b.kind == DetectionKind::TopFace) {
        // One circle found twice (a lid and its rim as two faces): the graspable one stays,
        // else the one that saw more of its rim.
        if (i > j || std::abs(a.radius_m - b.radius_m) > cfg.same_radius_ratio * std::max(a.radius_m, b.radius_m)) continue;
        if (!onAxis(b.centroid, a.centroid, a.axis, a.radius_m) || std::abs((b.centroid - a.centroid).dot(a.axis)) > offset(a.radius_m))
          continue;
        const bool keep_a = a.graspable != b.graspable ? a.graspable : a.quality.arc_deg >= b.quality.arc_deg;
        gone[keep_a ? j : i] = 1;
        continue;
      }
      if (a.kind != DetectionKind::Cylinder || b.kind != DetectionKind::Cylinder) continue;
      if (a.radius_m < b.radius_m || (a.radius_m == b.radius_m && i > j)) continue;  // a: the thicker
      const Eigen::Vector3d pa = axisPoint(a), pb = axisPoint(b);
      if (!onAxis(pb, pa, a.axis, a.radius_m)) continue;
      // Both extents in t along a's axis from a's axis point (b's point u along b: t = sb + sign u).
      const double sign = a.axis.dot(b.axis) < 0 ? -1.0 : 1.0;
      const double sb = (pb - pa).dot(a.axis);
      const double b0 = sb + sign * extent[j].first, b1 = sb + sign * extent[j].second;
      const double blo = std::min(b0, b1), bhi = std::max(b0, b1);
      const double lo = std::min(extent[i].first, blo), hi = std::max(extent[i].second, bhi);
      const double gap = (hi - lo) - (extent[i].second - extent[i].first) - (bhi - blo);
      if (gap > cfg.max_hidden_gap_per_radius * a.radius_m) continue;
      if (gap > cfg.max_gap_per_radius * a.radius_m) {
        const bool b_first = bhi < extent[i].first;
        const double g0 = b_first ? bhi : extent[i].second, g1 = b_first ? extent[i].first : blo;
        if (b.radius_m < (1 - cfg.same_radius_ratio) * a.radius_m || seenThrough(pa, a.axis, a.radius_m, g0 + voxel, g1 - voxel))
          continue;
      }
      if (b.radius_m >= (1 - cfg.same_radius_ratio) * a.radius_m) {
        const bool keep_a = a.inliers >= b.inliers;
        Detection& keep = keep_a ? a : b;
        keep.length_seen_m = a.length_seen_m + b.length_seen_m;
        keep.length_m = hi - lo;
        keep.pieces = a.pieces + b.pieces;
        if (keep_a) {
          extent[i] = {lo, hi};
        } else {
          const double u0 = sign * (lo - sb), u1 = sign * (hi - sb);
          extent[j] = {std::min(u0, u1), std::max(u0, u1)};
        }
        gone[keep_a ? j : i] = 1;
      } else if (b.radius_m < cfg.neck_ratio * a.radius_m && b.graspable) {
        b.graspable = false;
        b.refusal = "a neck beside a thicker body (the grasp goes on the body)";
      }
    }
  }
  std::size_t w = 0;
  for (std::size_t i = 0; i < dets.size(); ++i)
    if (!gone[i]) dets[w++] = std::move(dets[i]);
  dets.resize(w);
}

}  // namespace

// RawRims (raw_rims.h).
RawRims::RawRims(const OrganizedCloud& c)
    : c_(c), rows_(rowsMatch(c) ? c.rows : 1), cols_(rowsMatch(c) ? c.cols : static_cast<int>(c.xyz.size())) {
  buildBoxes();
}

void RawRims::refine(Detection& d, const PerceptionConfig& cfg, const Scale& scale, double min_coverage) const {
  // A circle that is not a number has no ring to look in (it would take every point of the cloud).
  if (c_.xyz.empty() || !d.centroid.allFinite() || !d.axis.allFinite() || !(d.radius_m > 0 && d.radius_m < 1.0)) return;
  const double v = cfg.voxel_m;
  const Eigen::Vector3d n = d.axis;
  const Eigen::Vector3d c0 = d.centroid;
  const double r0 = d.radius_m;
  Eigen::Vector3d centre = d.centroid;
  double radius = d.radius_m;
  bool found = false;
  double arc_deg = 0;
  for (int step = 0; step < kMaxSteps; ++step) {
    Circle circle;
    Eigen::Vector3d e1, e2;
    if (!refitOnce(centre + d.rim_height_m * n, radius, n, cfg, scale, circle, e1, e2) ||
        circle.coverage < std::max(min_coverage, cfg.top_face.rim_min_coverage) || std::abs(circle.radius - radius) > 1.5 * v)
      break;
    const Eigen::Vector3d next = centre + circle.centre.x() * e1 + circle.centre.y() * e2;
    // Off the first circle by more than a few voxels: another face's points, not this rim.
    if ((next - c0).norm() > kMaxShiftVoxels * v || std::abs(circle.radius - r0) > kMaxShiftVoxels * v) break;
    // A refit that fewer rim sectors agree with than the last one is not taken: the last stands.
    if (found && circle.coverage < arc_deg / 360.0) break;
    const double moved = std::max((next - centre).norm(), std::abs(circle.radius - radius));
    centre = next;
    radius = circle.radius;
    arc_deg = 360.0 * circle.coverage;
    found = true;
    if (moved < 0.05 * v) break;
  }
  if (!found) return;
  d.radius_from_rim = true;
  d.radius_from_image = false;
  d.T_B_T.translation() += centre - d.centroid;  // the cup's pose goes with the centre (its turn does not depend on it)
  d.centroid = centre;
  d.radius_m = radius;
  d.quality.arc_deg = arc_deg;
}

bool RawRims::refitOnce(const Eigen::Vector3d& c, double radius, const Eigen::Vector3d& n, const PerceptionConfig& cfg,
                      const Scale& scale, Circle& out, Eigen::Vector3d& e1, Eigen::Vector3d& e2) const {
  const double v = cfg.voxel_m;
  const double band = std::max(cfg.top_face.rim_drop_per_noise * scale.noise_m, cfg.top_face.rim_drop_per_voxel * v);
  e1 = n.unitOrthogonal();
  e2 = n.cross(e1);
  const double r_lo = radius - 2.5 * v, r_hi = radius + 2 * v;
  // The box round the ring, open upwards along the face's normal: what is higher beyond the
  // rim (a taller neighbour covering it) counts however high it is.
  Eigen::Vector3f lo = (c - Eigen::Vector3d::Constant(r_hi + band)).cast<float>();
  Eigen::Vector3f hi = (c + Eigen::Vector3d::Constant(r_hi + band)).cast<float>();
  if (n.z() >= 0) hi.z() = std::numeric_limits<float>::infinity();
  else lo.z() = -std::numeric_limits<float>::infinity();
  std::array<double, kRimSectors> cop_r, high_r;
  std::array<Eigen::Vector2d, kRimSectors> cop{};
  cop_r.fill(-1.0);
  high_r.fill(-1.0);
  auto misses = [&](const Box& b) { return (b.first.array() > hi.array()).any() || (b.second.array() < lo.array()).any(); };
  const int blocks = (cols_ + kBlockCols - 1) / kBlockCols;
  for (int row = 0; row < rows_; ++row) {
    if (misses(boxes_[static_cast<std::size_t>(row)])) continue;
    for (int col = 0; col < cols_; ++col) {
      if (col % kBlockCols == 0 &&
          misses(block_boxes_[static_cast<std::size_t>(row) * static_cast<std::size_t>(blocks) + static_cast<std::size_t>(col / kBlockCols)])) {
        col += kBlockCols - 1;  // none of this block's points is near the face
        continue;
      }
      const Eigen::Vector3f& p = c_.xyz[static_cast<std::size_t>(row) * cols_ + col];
      if (!p.allFinite()) continue;
      const Eigen::Vector3d q = p.cast<double>() - c;
      const double h = q.dot(n);
      if (h < -band) continue;
      const Eigen::Vector2d uv(q.dot(e1), q.dot(e2));
      const double rho = uv.norm();
      if (rho < r_lo || rho > r_hi) continue;
      const auto k = static_cast<std::size_t>(sectorOf(uv));
      if (h <= band) {
        if (rho > cop_r[k]) {
          cop_r[k] = rho;
          cop[k] = uv;
        }
      } else {
        high_r[k] = std::max(high_r[k], rho);
      }
    }
  }
  std::vector<Eigen::Vector2d> pts;
  for (std::size_t k = 0; k < static_cast<std::size_t>(kRimSectors); ++k)
    if (cop_r[k] > 0 && high_r[k] < cop_r[k]) pts.push_back(cop[k]);
  const auto circle = fitRim(pts, cfg.top_face.rim_raw_tolerance_per_spacing * scale.spacing_m,
                             cfg.top_face.rim_raw_bias_per_spacing * scale.spacing_m, cfg.top_face.rim_min_points);
  if (!circle) return false;
  out = {circle->centre, circle->radius, circle->coverage};
  return true;
}

void RawRims::buildBoxes() {
  const Box empty{Eigen::Vector3f::Constant(1e30f), Eigen::Vector3f::Constant(-1e30f)};
  boxes_.assign(static_cast<std::size_t>(rows_), empty);
  const std::size_t blocks = static_cast<std::size_t>((cols_ + kBlockCols - 1) / kBlockCols);
  block_boxes_.assign(static_cast<std::size_t>(rows_) * blocks, empty);
  if (c_.xyz.empty()) return;
  parallelEach(static_cast<std::size_t>(rows_), 64, [&](std::size_t row) {
    auto& b = boxes_[row];
    for (int col = 0; col < cols_; ++col) {
      const Eigen::Vector3f& p = c_.xyz[row * static_cast<std::size_t>(cols_) + static_cast<std::size_t>(col)];
      if (!p.allFinite()) continue;
      auto& bb = block_boxes_[row * blocks + static_cast<std::size_t>(col / kBlockCols)];
      bb.first = bb.first.cwiseMin(p);
      bb.second = bb.second.cwiseMax(p);
      b.first = b.first.cwiseMin(p);
      b.second = b.second.cwiseMax(p);
    }
  });
}

bool RawRims::rowsMatch(const OrganizedCloud& c) {
  return c.rows > 0 && c.cols > 0 && static_cast<std::size_t>(c.rows) * static_cast<std::size_t>(c.cols) == c.xyz.size();
}

namespace {

// Open ends of standing tubes: a ring one or two voxels wide whose point normals lean every
// way (the neighbourhood reaches over both edges of the wall), so region growing leaves it in
// pieces too small to keep (or too thin to pick) and the outlier filter thins it where few
// walls are seen around it. Those points (the ones of no region, of regions that gave nothing
// to pick, and the filtered ones) are linked where the surface between them is gentle (rising
// less than ring_max_slope_deg along the link, whatever the normals); a linked set whose
// top layer faces the sensor and lies on a circle all round, with nothing at its height
// inside, is the tube's end: a top face, not graspable, in place of the pieces. Each ring
// becomes a patch (filtered points it takes are added to the cloud).
void detectRings(PerceptionOutput& out, const PerceptionInput& in, const PerceptionConfig& cfg, const Scale& scale) {
  const TopFaceConfig& tf = cfg.top_face;
  const std::size_t n = out.cloud.size();
  if (!tf.ring_detect || n == 0) return;
  std::vector<char> used(n, 0);
  std::vector<int> det_of(out.patches.size(), -1);
  for (std::size_t j = 0; j < out.detections.size(); ++j)
    if (out.detections[j].patch >= 0) det_of[static_cast<std::size_t>(out.detections[j].patch)] = static_cast<int>(j);
  for (std::size_t p = 0; p < out.patches.size(); ++p)
    if (det_of[p] >= 0 && out.detections[static_cast<std::size_t>(det_of[p])].graspable)
      for (int k : out.patches[p]) used[static_cast<std::size_t>(k)] = 1;
  // The candidates as a cloud of their own; origin[i] is the point's index in out.cloud, or
  // -1 for a filtered point.
  Cloud cand;
  std::vector<int> origin;
  for (std::size_t i = 0; i < n; ++i) {
    if (used[i] || !out.cloud.xyz[i].allFinite()) continue;
    cand.xyz.push_back(out.cloud.xyz[i]);
    origin.push_back(static_cast<int>(i));
  }
  for (const auto& p : out.filtered) {
    if (!p.allFinite()) continue;
    cand.xyz.push_back(p);
    origin.push_back(-1);
  }
  cand.normals.assign(cand.size(), Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  const int m = static_cast<int>(cand.size());
  if (m < tf.ring_min_points) return;
  const double v = cfg.voxel_m, link = 2.5 * v, slope = std::tan(deg2rad(tf.ring_max_slope_deg));
  const double rise = 2 * scale.noise_m;
  const NeighbourLists nb = radiusNeighbours(cand.xyz, static_cast<float>(link));
  std::vector<int> parent(static_cast<std::size_t>(m));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[static_cast<std::size_t>(x)] != x)
      x = parent[static_cast<std::size_t>(x)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
    return x;
  };
  for (int i = 0; i < m; ++i) {
    const Eigen::Vector3d p = cand.xyz[static_cast<std::size_t>(i)].cast<double>();
    const Eigen::Vector3d up = upAt(in, p);
    for (const Neighbour& nn : nb[static_cast<std::size_t>(i)]) {
      if (nn.j <= i) continue;
      const Eigen::Vector3d d = cand.xyz[static_cast<std::size_t>(nn.j)].cast<double>() - p;
      if (std::abs(d.dot(up)) > slope * (d - d.dot(up) * up).norm() + rise) continue;
      parent[static_cast<std::size_t>(find(i))] = find(nn.j);
    }
  }
  std::unordered_map<int, std::vector<int>> sets;
  for (int i = 0; i < m; ++i) sets[find(i)].push_back(i);
  std::vector<std::vector<int>> found;
  for (auto& [root, idx] : sets)
    if (static_cast<int>(idx.size()) >= tf.ring_min_points) found.push_back(std::move(idx));
  std::sort(found.begin(), found.end());  // deterministic whatever the hash order (each set is in index order)
  const double band = std::max(tf.rim_drop_per_noise * scale.noise_m, tf.rim_drop_per_voxel * v);
  std::vector<char> gone(out.detections.size(), 0);
  const std::size_t first_ring = out.detections.size();
  // A ring seen in pieces (a gap where a neighbour or the shadow hides the wall) is several
  // sets: each piece's circle is kept, and pieces on one circle are tried together.
  struct Arc {
    std::vector<int> idx;
    Eigen::Vector3d centre, normal;
    double radius;
  };
  std::vector<Arc> arcs;
  auto tryRing = [&](const std::vector<int>& idx, std::vector<Arc>* arcs_out) {
    if (static_cast<int>(idx.size()) < tf.ring_min_points) return;
    const Cloud patch = extractPatch(cand, idx);
    PatchPca pca = patchPca(patch);
    const Eigen::Vector3d to_view = (in.viewpoint.cast<double>() - pca.mean).normalized();
    if (pca.normal.dot(to_view) < 0) pca.normal = -pca.normal;
    if (!(pca.normal.dot(to_view) >= std::cos(deg2rad(tf.max_tilt_deg)))) return;  // also a viewpoint on the ring
    const Eigen::Vector3d e1 = pca.normal.unitOrthogonal(), e2 = pca.normal.cross(e1);
    std::vector<Eigen::Vector2d> pts;
    for (const auto& x : patch.xyz) {
      const Eigen::Vector3d q = x.cast<double>() - pca.mean;
      if (std::abs(q.dot(pca.normal)) <= band) pts.push_back({q.dot(e1), q.dot(e2)});
    }
    if (static_cast<double>(pts.size()) < 0.8 * static_cast<double>(patch.size())) return;  // not one flat ring
    // Coverage in sectors a voxel and a half long.
    const auto circle = fitRim(pts, tf.rim_tolerance_per_voxel * v, 0.0, tf.ring_min_points, 1.5 * v);
    if (!circle || circle->radius < 2 * v || circle->inliers < 0.8 * static_cast<double>(pts.size())) return;  // no circle
    if (circle->coverage < tf.ring_min_coverage) {
      // A piece of a ring: kept to be joined with the other pieces of the same circle.
      if (arcs_out) arcs_out->push_back({idx, pca.mean + circle->centre.x() * e1 + circle->centre.y() * e2, pca.normal, circle->radius});
      return;  // not a circle all round
    }
    std::vector<double> rho;
    for (const auto& q : pts)
      if (const double r = (q - circle->centre).norm(); std::abs(r - circle->radius) < tf.rim_tolerance_per_voxel * v) rho.push_back(r);
    if (rho.empty()) return;
    std::sort(rho.begin(), rho.end());
    // The outer edge: the outermost points of the wall's width, as a face's rim.
    const double radius = rho[rho.size() * 9 / 10] + tf.rim_bias_per_voxel * v / 2;
    if (radius < cfg.estimator.min_radius_m || radius > cfg.estimator.max_radius_m || radius < 2 * v) return;
    // The ring's height: its upper points (voxels mixed with the walls below lie lower), of
    // the scan's own points when there are enough.
    std::vector<double> ring_h, all_h;
    for (std::size_t i = 0; i < idx.size(); ++i) {
      all_h.push_back((patch.xyz[i].cast<double>() - pca.mean).dot(pca.normal));
      if (origin[static_cast<std::size_t>(idx[i])] >= 0) ring_h.push_back(all_h.back());
    }
    if (static_cast<int>(ring_h.size()) < tf.ring_min_points) ring_h = all_h;
    std::nth_element(ring_h.begin(), ring_h.begin() + static_cast<std::ptrdiff_t>(ring_h.size() * 9 / 10), ring_h.end());
    const Eigen::Vector3d centre = pca.mean + circle->centre.x() * e1 + circle->centre.y() * e2 + ring_h[ring_h.size() * 9 / 10] * pca.normal;
    // Open: nothing at the ring's height inside it (a lid's rim left over around its face is
    // no ring; a part lying across the end, higher, is no lid), and no face found there
    // already.
    int inside = 0;
    for (const auto& x : out.cloud.xyz) {
      const Eigen::Vector3d q = x.cast<double>() - centre;
      const double h = q.dot(pca.normal);
      if (h > -tf.recess_max_m && h < band && (q - h * pca.normal).norm() < 0.6 * radius) ++inside;
    }
    if (inside > 0.05 * static_cast<double>(idx.size())) return;
    bool known = false;
    for (std::size_t j = 0; j < out.detections.size(); ++j)
      known = known || (!gone[j] && out.detections[j].kind == DetectionKind::TopFace && (out.detections[j].centroid - centre).norm() < radius);
    if (known) return;
    // The ring's points in the cloud (the filtered ones added to it).
    std::vector<int> ring;
    for (int k : idx) {
      int o = origin[static_cast<std::size_t>(k)];
      if (o < 0) {
        o = static_cast<int>(out.cloud.size());
        out.cloud.xyz.push_back(cand.xyz[static_cast<std::size_t>(k)]);
        out.cloud.normals.push_back(pca.normal.cast<float>());
        out.cloud.curvature.push_back(1.0f);
      }
      ring.push_back(o);
    }
    // The ring is what the regions its points were in had found pieces of, and what was
    // found on it or inside the tube below it (its inner wall) and is not to be picked.
    std::vector<char> in_ring(out.cloud.size(), 0);
    for (int k : ring) in_ring[static_cast<std::size_t>(k)] = 1;
    for (std::size_t j = 0; j < first_ring; ++j) {
      const int p = out.detections[j].patch;
      if (out.detections[j].graspable || p < 0) continue;
      const auto& pi = out.patches[static_cast<std::size_t>(p)];
      const auto shared = std::count_if(pi.begin(), pi.end(), [&](int k) { return in_ring[static_cast<std::size_t>(k)] != 0; });
      const Eigen::Vector3d q = out.detections[j].centroid - centre;
      const double depth = -q.dot(pca.normal);  // the scanner sees a tube's inner wall near its end only
      const bool inside_tube = depth >= -band && depth <= 3 * radius && (q + depth * pca.normal).norm() <= radius + 2 * v;
      if (inside_tube || 2 * shared >= static_cast<std::ptrdiff_t>(pi.size())) gone[j] = 1;
    }
    Detection d;
    d.kind = DetectionKind::TopFace;
    d.patch = static_cast<int>(out.patches.size());
    d.axis = pca.normal;
    d.approach_normal = pca.normal;
    d.centroid = centre;
    d.radius_m = radius;
    d.patch_size_m = 2 * radius;
    d.radius_from_rim = true;
    d.quality.arc_deg = 360.0 * circle->coverage;
    d.inliers = static_cast<int>(ring.size());
    d.extent_along_m = d.extent_across_m = 2 * radius;
    d.graspable = false;
    d.refusal = "a ring, no face in the middle (an open end)";
    d.T_B_T = approachPose(d.centroid, d.approach_normal, pca.major);
    out.detections.push_back(d);
    gone.push_back(0);
    out.patches.push_back(std::move(ring));
  };
  for (const auto& set : found) {
    // The set's top layer: the ring itself, without the walls below it that mixed voxels
    // linked to it (the inner wall's rows of voxels are circles too). Heights along the
    // vertical, then along the layer's own normal (a tube may lean).
    const Eigen::Vector3d mean = patchPca(extractPatch(cand, set)).mean;
    Eigen::Vector3d up = upAt(in, mean);
    std::vector<int> idx;
    for (int round = 0; round < 2; ++round) {
      // The top from the scan's own points: those the outlier filter dropped (glints, mixed
      // pixels) may stand above the ring; they join it only within the band.
      std::vector<double> hs, sorted;
      for (int k : set) {
        hs.push_back((cand.xyz[static_cast<std::size_t>(k)].cast<double>() - mean).dot(up));
        if (origin[static_cast<std::size_t>(k)] >= 0) sorted.push_back(hs.back());
      }
      if (static_cast<int>(sorted.size()) < tf.ring_min_points) sorted = hs;
      std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() * 97 / 100), sorted.end());
      const double top = sorted[sorted.size() * 97 / 100];
      idx.clear();
      for (std::size_t i = 0; i < set.size(); ++i)
        if (hs[i] >= top - band) idx.push_back(set[i]);
      if (idx.size() < 3) break;
      const Eigen::Vector3d nl = patchPca(extractPatch(cand, idx)).normal;
      up = nl.dot(up) < 0 ? Eigen::Vector3d(-nl) : nl;
    }
    tryRing(idx, &arcs);
  }
  // Pieces that may lie on one circle (a piece's circle is loose: centres within half the
  // radius across and a band in height, radii within two voxels, planes within 10 deg) are
  // joined greedily in order and tried as one ring, which must then pass as any ring does.
  std::vector<char> joined(arcs.size(), 0);
  for (std::size_t i = 0; i < arcs.size(); ++i) {
    if (joined[i]) continue;
    std::vector<int> idx = arcs[i].idx;
    int pieces = 1;
    for (std::size_t j = i + 1; j < arcs.size(); ++j) {
      const Eigen::Vector3d d = arcs[j].centre - arcs[i].centre;
      const double along = d.dot(arcs[i].normal), across = (d - along * arcs[i].normal).norm();
      if (joined[j] || across > std::max(2 * v, 0.5 * arcs[i].radius) || std::abs(along) > band ||
          std::abs(arcs[j].radius - arcs[i].radius) > 2 * v || arcs[j].normal.dot(arcs[i].normal) < std::cos(deg2rad(10)))
        continue;
      joined[j] = 1;
      ++pieces;
      idx.insert(idx.end(), arcs[j].idx.begin(), arcs[j].idx.end());
    }
    if (pieces < 2) continue;
    std::sort(idx.begin(), idx.end());
    idx.erase(std::unique(idx.begin(), idx.end()), idx.end());
    tryRing(idx, nullptr);
  }
  std::size_t w = 0;
  for (std::size_t j = 0; j < out.detections.size(); ++j)
    if (!gone[j]) out.detections[w++] = std::move(out.detections[j]);
  out.detections.resize(w);
}

}  // namespace

void fitPatches(PerceptionOutput& out, const PerceptionInput& in, const PerceptionConfig& base) {
  StageTimer timer(out.timings_ms);
  const PerceptionConfig cfg = scaledConfig(base, out.scale);
  out.detections.clear();
  // The patches over a few threads (their sizes vary); each fit is seeded on its own and
  // writes its own slot, so the answer does not depend on the split.
  std::vector<std::optional<Detection>> found(out.patches.size());
  parallelEach(found.size(), 8, [&](std::size_t p) {
    found[p] = detectPatch(out.cloud, out.patches[p], static_cast<int>(p), in, cfg, out.scale);
  });
  for (auto& d : found)
    if (d) out.detections.push_back(std::move(*d));
  timer.lap("fit");
  detectRings(out, in, cfg, out.scale);
  timer.lap("rings");
  if (in.cloud && cfg.top_face.rim_raw) {
    const RawRims raw(*in.cloud);
    // The camera's circle gives way to the laser's where the laser saw enough of the rim. A face
    // whose circle only its patch gave (the voxels' rim too thin to fit) is refitted too, from
    // the patch's middle: it gets the rim's centre and radius where the raw scan shows enough of
    // it, and keeps its refusal (graspability was judged on what the voxels showed).
    parallelEach(out.detections.size(), 4, [&](std::size_t i) {
      Detection& d = out.detections[i];
      if (d.kind == DetectionKind::TopFace)
        raw.refine(d, cfg, out.scale, d.radius_from_image ? cfg.top_face.rim_raw_over_image : 0.0);
    });
  }
  timer.lap("rims");
  if (cfg.coaxial.merge) mergeCoaxial(out.detections, cfg.coaxial, out.cloud, in, cfg.voxel_m);
  timer.lap("merge");
}

PerceptionOutput perceive(const PerceptionInput& in, const PerceptionConfig& cfg) {
  PerceptionOutput out = segment(in, cfg);
  fitPatches(out, in, cfg);
  return out;
}

}  // namespace cell::perception

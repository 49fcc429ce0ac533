#include "perception/pipeline.h"

#include <algorithm>
#include <chrono>
#include <unordered_map>
#include <cmath>

#include "common/geometry.h"
#include "perception/cylinder.h"
#include "perception/patch.h"
#include "perception/preprocess.h"
#include "perception/region_growing.h"
#include "perception/top_face.h"
#include "neighbours.h"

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

// Inlier ratio, visible arc, residual RMS of a cylinder fit, and the patch's plane RMS.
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
  double ss = 0;
  for (int k : fit.inliers) {
    const Eigen::Vector3d d = patch.xyz[static_cast<std::size_t>(k)].cast<double>() - fit.axis_point;
    const Eigen::Vector3d radial = d - d.dot(fit.axis) * fit.axis;
    const double e = radial.norm() - fit.radius;
    ss += e * e;
    ang.push_back(std::atan2(radial.dot(w), radial.dot(u)));
  }
  q.rms_m = std::sqrt(ss / static_cast<double>(fit.inliers.size()));
  // The arc spanned by the middle 96 % of the angles (a stray inlier does not widen it).
  std::sort(ang.begin(), ang.end());
  const std::size_t lo = ang.size() / 50, hi = ang.size() - 1 - ang.size() / 50;
  q.arc_deg = rad2deg(ang[hi] - ang[lo]);
  return q;
}

// Share of the points around a planar patch (within `ring` of it in its plane) that continue
// its plane (within `band` of it): a standing object's top face drops away at its rim, a piece
// of a table or of a larger face does not.
double coplanarRingShare(const Cloud& cloud, const std::vector<int>& patch_idx, const PatchPca& pca, double band,
                         double ring) {
  if (patch_idx.empty()) return 0;
  const Eigen::Vector3d n = pca.normal;
  const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
  // The patch's points on a 2-D grid of cell `ring` in its plane.
  std::unordered_map<uint64_t, std::vector<Eigen::Vector2d>> grid;
  const auto cell = [&](const Eigen::Vector2d& q) {
    const auto ix = static_cast<int64_t>(std::floor(q.x() / ring)), iy = static_cast<int64_t>(std::floor(q.y() / ring));
    return std::pair{ix, iy};
  };
  const auto key = [](int64_t ix, int64_t iy) { return (static_cast<uint64_t>(ix + (1 << 30)) << 32) | static_cast<uint64_t>(iy + (1 << 30)); };
  std::vector<char> in_patch(cloud.size(), 0);
  double rmax = 0;
  for (int i : patch_idx) {
    in_patch[static_cast<std::size_t>(i)] = 1;
    const Eigen::Vector3d d = cloud.xyz[static_cast<std::size_t>(i)].cast<double>() - pca.mean;
    const Eigen::Vector2d q(d.dot(e1), d.dot(e2));
    rmax = std::max(rmax, q.norm());
    const auto [ix, iy] = cell(q);
    grid[key(ix, iy)].push_back(q);
  }
  int coplanar = 0, other = 0;
  const double reach = rmax + ring;
  for (std::size_t j = 0; j < cloud.size(); ++j) {
    if (in_patch[j]) continue;
    const Eigen::Vector3d d = cloud.xyz[j].cast<double>() - pca.mean;
    const Eigen::Vector2d q(d.dot(e1), d.dot(e2));
    if (q.squaredNorm() > reach * reach) continue;
    const auto [ix, iy] = cell(q);
    bool near = false;
    for (int64_t dx = -1; dx <= 1 && !near; ++dx) {
      for (int64_t dy = -1; dy <= 1 && !near; ++dy) {
        const auto it = grid.find(key(ix + dx, iy + dy));
        if (it == grid.end()) continue;
        for (const auto& p : it->second)
          if ((p - q).squaredNorm() < ring * ring) {
            near = true;
            break;
          }
      }
    }
    if (!near) continue;
    if (std::abs(d.dot(n)) < band) ++coplanar;
    else ++other;
  }
  return coplanar + other > 0 ? static_cast<double>(coplanar) / (coplanar + other) : 0.0;
}

}  // namespace

std::optional<Detection> detectPatch(const Cloud& cloud, const std::vector<int>& patch_idx, int patch_index,
                                     const PerceptionInput& in, const PerceptionConfig& cfg) {
  const Cloud patch = extractPatch(cloud, patch_idx);
  const PatchPca pca = patchPca(patch);
  Detection d;
  d.patch = patch_index;
  if (isPlanar(pca, cfg.planar_curvature_max)) {
    // Only faces looking towards the sensor are top faces of standing objects; steeper
    // planes are the end caps of lying cylinders, which the gripper cannot reach.
    const Eigen::Vector3d to_view = (in.viewpoint.cast<double>() - pca.mean).normalized();
    if (pca.normal.dot(to_view) < std::cos(deg2rad(cfg.top_face.max_tilt_deg))) return std::nullopt;
    // A piece of a larger plane (a table, a bin floor, a big face split by noise) is no top face.
    const double band = std::max(cfg.top_face.rim_drop_per_noise * cfg.quality.noise_m, cfg.top_face.rim_drop_per_voxel * cfg.voxel_m);
    if (coplanarRingShare(cloud, patch_idx, pca, band, cfg.top_face.ring_per_voxel * cfg.voxel_m) > cfg.top_face.max_coplanar_ring)
      return std::nullopt;
    d.kind = DetectionKind::TopFace;
    d.axis = pca.normal;
    d.approach_normal = pca.normal;
    d.centroid = pca.mean;
    d.radius_m = radiusPrior(pca, cfg.top_face);
    d.patch_size_m = topFacePatchSize(pca);
    if (in.camera && !in.image.empty()) {
      const auto tf = detectTopFace(patch, pca, in.image, *in.camera, in.T_B_C, cfg.top_face);
      if (tf) {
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
  if (d.kind == DetectionKind::Cylinder && d.graspable) {
    const QualityConfig& q = cfg.quality;
    const char* why = nullptr;
    if (d.quality.inlier_ratio < q.min_inlier_ratio) why = "few inliers";
    else if (d.quality.arc_deg < q.min_arc_deg) why = "arc too short for its radius";
    else if (d.quality.plane_rms_m < q.flat_ratio * std::max(d.quality.rms_m, q.noise_m)) why = "flat, not a cylinder";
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
  cfg.quality.noise_m = scale.noise_m;
  return cfg;
}

namespace {

// Crop and voxelize at the configured voxel; with scale "auto", measure the cloud there and,
// when it is sparser or noisier than that voxel suits, do it again at the voxel it asks for
// (at most twice more: the measure of a sparse cloud is better at the coarser voxel).
Cloud preprocessAtScale(const PerceptionInput& in, const PerceptionConfig& cfg, Scale& scale) {
  const bool automatic = cfg.scale == "auto";
  VoxelStats st;
  double v = cfg.voxel_m;
  Cloud all = cropAndVoxelize(*in.cloud, in.bin, cfg.crop, v, automatic ? &st : nullptr);
  ScaleChoice measured;
  if (automatic) {
    measured = measureScale(st);
    // An organized cloud's rows give the noise directly; the voxels' off-plane spread is the
    // measure for unorganized clouds (it saturates once the noise nears a quarter voxel).
    const double row_noise = organizedNoise(*in.cloud, in.bin, cfg.crop);
    if (std::isfinite(row_noise)) measured.noise_m = row_noise;
    const double want = autoVoxel(measured, cfg);
    if (want > 1.2 * v) {
      v = want;
      all = cropAndVoxelize(*in.cloud, in.bin, cfg.crop, v);
    }
  }
  const ScaleChoice c = scalesAt(measured, v, cfg);
  scale.automatic = c.automatic;
  scale.spacing_m = c.spacing_m;
  scale.noise_m = std::isfinite(c.noise_m) ? c.noise_m : 0.0;
  scale.voxel_m = c.voxel_m;
  scale.normal_radius_m = c.normal_radius_m;
  scale.region_radius_m = c.region_radius_m;
  scale.inlier_m = c.inlier_m;
  scale.region_min_size = std::max(10, static_cast<int>(std::lround(cfg.region().min_size * c.min_size_factor)));
  if (!automatic) scale.region_min_size = cfg.region().min_size;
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
    if (!keep[i]) continue;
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

void fitPatches(PerceptionOutput& out, const PerceptionInput& in, const PerceptionConfig& base) {
  StageTimer timer(out.timings_ms);
  const PerceptionConfig cfg = scaledConfig(base, out.scale);
  out.detections.clear();
  for (std::size_t p = 0; p < out.patches.size(); ++p) {
    if (auto d = detectPatch(out.cloud, out.patches[p], static_cast<int>(p), in, cfg)) out.detections.push_back(*d);
  }
  timer.lap("fit");
}

PerceptionOutput perceive(const PerceptionInput& in, const PerceptionConfig& cfg) {
  PerceptionOutput out = segment(in, cfg);
  fitPatches(out, in, cfg);
  return out;
}

}  // namespace cell::perception

#include "perception/pipeline.h"

#include <algorithm>
#include <chrono>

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
  }
  d.graspable = graspable(d.extent_along_m, d.extent_across_m, cfg.graspability);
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

PerceptionOutput segment(const PerceptionInput& in, const PerceptionConfig& cfg) {
  PerceptionOutput out;
  StageTimer timer(out.timings_ms);
  Cloud all = cropAndVoxelize(*in.cloud, in.bin, cfg.crop, cfg.voxel_m);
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

void fitPatches(PerceptionOutput& out, const PerceptionInput& in, const PerceptionConfig& cfg) {
  StageTimer timer(out.timings_ms);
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

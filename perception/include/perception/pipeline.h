#pragma once
// The perception pipeline in one short function: crop -> voxel -> outliers -> normals ->
// region growing -> per patch: PCA classification -> cylinder estimator (curved) or top-face
// circle (planar) -> graspability and approach pose. Each stage's time is measured.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/camera_model.h"
#include "common/config_types.h"
#include "common/geometry.h"
#include "perception/cloud.h"
#include "perception/config.h"
#include "perception/preprocess.h"
#include "perception/uncertainty.h"
#include "perception/image.h"

namespace cell::perception {

/// What a detection is: a lying cylinder's curved surface, or a standing object's top face.
enum class DetectionKind { Cylinder, TopFace };
/// "cylinder" | "top_face", as the journal, the telemetry and the tools write it.
inline const char* toString(DetectionKind k) { return k == DetectionKind::Cylinder ? "cylinder" : "top_face"; }

/// How well a fit is supported. Cylinders: all four. Top faces: arc_deg is the share of the rim
/// the laser saw as a circle (0 without a rim fit), the rest 0.
struct FitQuality {
  double inlier_ratio = 0;  ///< inliers / patch points
  double arc_deg = 0;       ///< visible arc of the section (cylinders) or of the rim (top faces)
  double rms_m = 0;         ///< RMS residual of the inliers to the model
  double plane_rms_m = 0;   ///< RMS of the patch to its best plane (a cylinder must beat it)
  double axial_normal = 0;  ///< cylinders: median |point normal . axis| of the inliers (0 on a cylinder)
  /// cylinders: how fast the section's radius changes along the axis (a circle fitted to each
  /// half of the inliers along it: their radii's difference over the halves' distance): about
  /// 0 on a cylinder, large on a cone's slope (a bottle's shoulder).
  double taper = 0;
};

struct Detection {
  DetectionKind kind = DetectionKind::Cylinder;
  Eigen::Vector3d centroid{0, 0, 0};         ///< B [m]
  Eigen::Vector3d axis{0, 0, 1};             ///< cylinder axis, or the plane normal
  Eigen::Vector3d approach_normal{0, 0, 1};  ///< outward surface normal at the centroid
  double radius_m = 0;
  double length_m = 0;       ///< cylinders: the object's length over all its pieces
  double length_seen_m = 0;  ///< cylinders: how much of that length is seen
  int pieces = 1;            ///< cylinders: coaxial pieces merged into this detection
  double extent_along_m = 0;
  double extent_across_m = 0;
  int inliers = 0;
  int patch = -1;  ///< index into PerceptionOutput::patches
  bool graspable = false;
  /// Why it is not graspable (a static string; null when graspable): "too small for the cup",
  /// "few inliers", "arc too short", "flat, not a cylinder", ...
  const char* refusal = nullptr;
  FitQuality quality;
  Pose T_B_T = Pose::Identity();  ///< tool pose of the grasp
  double patch_size_m = 0;         ///< top faces: the laser patch's size for the radius prior
  bool radius_from_image = false;  ///< top faces: the radius is the camera's circle (else the rim's or the prior)
  bool radius_from_rim = false;    ///< top faces: centre and radius from the laser's true rim edges
  bool recessed = false;           ///< top faces: a lid inside a low rim; the circle is the rim's
  double rim_height_m = 0;         ///< ... the rim's height above the lid
  bool has_uncertainty = false;   ///< the covariances below are set (the scan geometry was given)
  Eigen::Matrix3d centroid_cov = Eigen::Matrix3d::Zero();  ///< analytic, m^2
  Eigen::Matrix3d normal_cov = Eigen::Matrix3d::Zero();
};

/// Where a top face's circle came from: "image" (camera), "rim" (laser) or "patch size";
/// "" for a cylinder.
inline const char* circleFrom(const Detection& d) {
  if (d.kind != DetectionKind::TopFace) return "";
  return d.radius_from_image ? "image" : d.radius_from_rim ? "rim" : "patch size";
}

struct PerceptionInput {
  const OrganizedCloud* cloud = nullptr;
  const BinGeometry* bin = nullptr;  ///< null: no crop (clouds that are not bin scans)
  Eigen::Vector3f viewpoint{0, 0, 0};  ///< normals are oriented towards it (the sensor)
  ImageView image;                     ///< optional: the view image for top faces
  const CameraModel* camera = nullptr;
  Pose T_B_C = Pose::Identity();
  const ScanGeometry* scan = nullptr;  ///< optional: for the analytic pose covariance
};

struct PerceptionOutput {
  Scale scale;
  Cloud cloud;  ///< preprocessed points with normals (indices of patches refer to it)
  std::vector<std::vector<int>> patches;
  /// Points the outlier filter took out of `cloud` (the ring stage looks at them again).
  std::vector<Eigen::Vector3f> filtered;
  std::vector<Detection> detections;
  std::vector<std::pair<std::string, double>> timings_ms;
  double totalMs() const {
    double t = 0;
    for (const auto& s : timings_ms) t += s.second;
    return t;
  }
};

PerceptionOutput perceive(const PerceptionInput& in, const PerceptionConfig& cfg);
/// The two halves of perceive(), for the controller's Segment and Fit states: the cloud
/// preprocessed and grown into patches (no detections yet) ...
PerceptionOutput segment(const PerceptionInput& in, const PerceptionConfig& cfg);
/// ... and a detection for each patch a model fits (replaces out.detections).
void fitPatches(PerceptionOutput& out, const PerceptionInput& in, const PerceptionConfig& cfg);

/// Fit the detection of one patch. `cfg` is the configuration at the cloud's scale
/// (scaledConfig(base, scale)); `scale` gives the measured noise. Empty when no model fits.
std::optional<Detection> detectPatch(const Cloud& cloud, const std::vector<int>& patch, int patch_index,
                                     const PerceptionInput& in, const PerceptionConfig& cfg, const Scale& scale);
/// The configuration with the scales of `scale` put in (voxel, normal radius, inlier threshold,
/// region min_size): what segment() and fitPatches() run with.
PerceptionConfig scaledConfig(const PerceptionConfig& cfg, const Scale& scale);

}  // namespace cell::perception

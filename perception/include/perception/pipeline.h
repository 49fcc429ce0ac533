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
#include "perception/uncertainty.h"
#include "perception/image.h"

namespace cell::perception {

/// What a detection is: a lying cylinder's curved surface, or a standing object's top face.
enum class DetectionKind { Cylinder, TopFace };
/// "cylinder" | "top_face", as the journal, the telemetry and the tools write it.
inline const char* toString(DetectionKind k) { return k == DetectionKind::Cylinder ? "cylinder" : "top_face"; }

struct Detection {
  DetectionKind kind = DetectionKind::Cylinder;
  Eigen::Vector3d centroid{0, 0, 0};         ///< B [m]
  Eigen::Vector3d axis{0, 0, 1};             ///< cylinder axis, or the plane normal
  Eigen::Vector3d approach_normal{0, 0, 1};  ///< outward surface normal at the centroid
  double radius_m = 0;
  double length_m = 0;
  double extent_along_m = 0;
  double extent_across_m = 0;
  int inliers = 0;
  int patch = -1;  ///< index into PerceptionOutput::patches
  bool graspable = false;
  Pose T_B_T = Pose::Identity();  ///< tool pose of the grasp
  double patch_size_m = 0;         ///< top faces: the laser patch's size for the radius prior
  bool radius_from_image = false;  ///< top faces: the radius is the camera's circle (else the prior)
  bool has_uncertainty = false;   ///< the covariances below are set (the scan geometry was given)
  Eigen::Matrix3d centroid_cov = Eigen::Matrix3d::Zero();  ///< analytic, m^2
  Eigen::Matrix3d normal_cov = Eigen::Matrix3d::Zero();
};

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
  Cloud cloud;  ///< preprocessed points with normals (indices of patches refer to it)
  std::vector<std::vector<int>> patches;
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

/// Fit the detection of one patch (used by perceive and by the controller after a
/// disturbance removed part of a patch). Empty when no model fits.
std::optional<Detection> detectPatch(const Cloud& cloud, const std::vector<int>& patch, int patch_index,
                                     const PerceptionInput& in, const PerceptionConfig& cfg);

}  // namespace cell::perception

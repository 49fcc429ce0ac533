#pragma once
// Sensor models of the simulated cell: a triangulation laser line scanner and a camera,
// rendering the World by ray casting. Pure functions of (world, pose, random stream).
#include <vector>

#include "common/camera_model.h"
#include "common/rng.h"
#include "drivers/config.h"
#include "drivers/sim/world.h"
#include "drivers/types.h"

namespace cell::sim {

/// Triangulation laser line scanner (scanCONTROL-like). Frame L: laser plane = x-z plane,
/// beams fan out around +z from the origin; the receiver sits at (0, baseline, 0). A point is
/// measured only when the receiver sees it (receiver-ray occlusion) and the material returns.
class SimScannerModel {
 public:
  SimScannerModel(const ScannerConfig& scanner, const SimConfig& sim);
  /// Render the profile seen from T_B_L into `out` (resized to points_per_profile).
  /// `hit_objects`, when given, receives the index of the object each point came from
  /// (-1 floor, -2 wall, -3 no return).
  void render(const World& world, const Pose& T_B_L, Rng& rng, Profile& out,
              std::vector<int>* hit_objects = nullptr) const;
  /// Beam direction of point i in L.
  Eigen::Vector3d beam(int i) const { return beams_[static_cast<std::size_t>(i)]; }

 private:
  const MaterialConfig& material(Material m) const;
  /// The ghost of `spot` (a mirror image in a wall seen by the receiver) in L, if any.
  bool wallGhost(const World& world, const Pose& T_B_L, const Eigen::Vector3d& receiver,
                 const Eigen::Vector3d& spot, Eigen::Vector3d& ghost_L) const;
  ScannerConfig sc_;
  SimConfig sim_;
  std::vector<Eigen::Vector3d> beams_;
};

/// Pinhole camera with distortion and a light at the camera: Lambertian shading, sensor noise
/// and an optional global illumination change per frame.
class SimCameraModel {
 public:
  SimCameraModel(const CameraIntrinsics& k, const SimConfig& sim);
  void render(const World& world, const Pose& T_B_C, Rng& rng, Image& out) const;
  const CameraModel& model() const { return model_; }

 private:
  CameraModel model_;
  SimConfig sim_;
  std::vector<Eigen::Vector3f> rays_C_;  ///< unit viewing ray per pixel (distortion included)
};

}  // namespace cell::sim

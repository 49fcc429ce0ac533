#pragma once
// The simulated cell shared by the mock sensors and the simulated robot: one World, its lock,
// and the renderers. Sensor threads render under the lock; grasps mutate under it.
#include <functional>
#include <memory>
#include <mutex>

#include "common/clock.h"
#include "drivers/config.h"
#include "drivers/sim/grasp.h"
#include "drivers/sim/scene_generator.h"
#include "drivers/sim/sim_sensors.h"

namespace cell::sim {

/// Where the flange is at a given time (the simulated robot's state), T_B_E.
using FlangePoseFn = std::function<Pose(int64_t t_ns)>;

class SimCell {
 public:
  SimCell(const BinGeometry& bin, const FramesConfig& frames, const CameraConfig& camera,
          const ScannerConfig& scanner, const SimConfig& sim);

  /// Generate a fresh pile (seeded); returns the number of objects placed.
  int generate(uint64_t seed);

  std::mutex& mutex() { return mutex_; }
  World& world() { return world_; }
  const SimConfig& config() const { return sim_; }
  const FramesConfig& frames() const { return frames_; }
  const SimScannerModel& scanner() const { return scanner_; }
  const SimCameraModel& camera() const;  ///< built on first use (precomputes pixel rays)

  /// Attempt a grasp with the cup at T_B_T; on success the object is lifted out.
  GraspOutcome grasp(const Pose& T_B_T, const GripperGeometry& g, Rng& rng,
                     std::vector<int>* nudged = nullptr);

 private:
  std::mutex mutex_;
  World world_;
  FramesConfig frames_;
  CameraConfig camera_cfg_;
  SimConfig sim_;
  SimScannerModel scanner_;
  mutable std::once_flag camera_once_;
  mutable std::unique_ptr<SimCameraModel> camera_;
};

}  // namespace cell::sim

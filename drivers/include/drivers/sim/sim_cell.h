#pragma once
// The simulated cell shared by the mock sensors and the simulated robot: one World, its lock,
// and the renderers. Sensor threads render under the lock; grasps mutate under it.
#include <deque>
#include <functional>
#include <memory>
#include <mutex>

#include "common/clock.h"
#include "common/pi_mutex.h"
#include "drivers/config.h"
#include "drivers/sim/grasp.h"
#include "drivers/sim/scene_generator.h"
#include "drivers/sim/sim_sensors.h"

namespace cell::sim {

/// Where the flange is at a given time (the simulated robot's state), T_B_E.
using FlangePoseFn = std::function<Pose(int64_t t_ns)>;

/// The frames the simulated cell really has: sim.commissioning's when true_frames, else the
/// config's.
FramesConfig trueFrames(const FramesConfig& nominal, const SimCommissioning& c);
BinGeometry trueBin(const BinGeometry& nominal, const SimCommissioning& c);

class SimCell {
 public:
  /// `frames` and `bin` are the config's (nominal): the cell holds the true ones.
  SimCell(const BinGeometry& bin, const FramesConfig& frames, const CameraConfig& camera,
          const ScannerConfig& scanner, const SimConfig& sim);

  /// Generate a fresh pile (seeded); returns the number of objects placed.
  int generate(uint64_t seed);

  PiMutex& mutex() { return mutex_; }
  World& world() { return world_; }
  const SimConfig& config() const { return sim_; }
  const FramesConfig& frames() const { return frames_; }
  const SimScannerModel& scanner() const { return scanner_; }
  const SimCameraModel& camera() const;  ///< built on first use (precomputes pixel rays)

  /// Where the flange really is at t when the robot reports `reported` there
  /// (sim.commissioning.robot_accuracy_m: each motion that starts from rest is made off by a
  /// fresh random offset of that sigma per axis; the reported pose itself when 0).
  Pose trueFlange(int64_t t_ns, const Pose& reported) const;
  /// The arm's reported pose each cycle (the simulated robot's motion callback): where its
  /// motions start.
  void noteFlange(int64_t t_ns, const Pose& reported);

  /// Attempt a grasp with the cup at T_B_T; on success the object is lifted out.
  GraspOutcome grasp(const Pose& T_B_T, const GripperGeometry& g, Rng& rng,
                     std::vector<int>* nudged = nullptr);

 private:
  PiMutex mutex_;
  World world_;
  FramesConfig frames_;
  CameraConfig camera_cfg_;
  SimConfig sim_;
  SimScannerModel scanner_;
  void seedField(uint64_t seed);
  struct Episode {
    int64_t start_ns;
    Eigen::Vector3d offset;
  };
  mutable PiMutex accuracy_mutex_;  ///< the robot's error (sensor threads read it)
  Rng accuracy_rng_{1};
  std::deque<Episode> episodes_;
  Pose last_ = Pose::Identity();
  bool have_last_ = false;
  int still_cycles_ = 0;
  mutable std::once_flag camera_once_;
  mutable std::unique_ptr<SimCameraModel> camera_;
};

}  // namespace cell::sim

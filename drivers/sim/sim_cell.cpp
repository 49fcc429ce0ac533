#include "drivers/sim/sim_cell.h"

#include <limits>

namespace cell::sim {

FramesConfig trueFrames(const FramesConfig& nominal, const SimCommissioning& c) {
  FramesConfig f = nominal;
  if (c.true_frames) {
    f.T_E_L = c.T_E_L;
    f.T_E_C = c.T_E_C;
  }
  return f;
}

BinGeometry trueBin(const BinGeometry& nominal, const SimCommissioning& c) {
  BinGeometry b = nominal;
  if (c.true_frames) b.T_B_bin = c.T_B_bin;
  return b;
}

SimCell::SimCell(const BinGeometry& bin, const FramesConfig& frames, const CameraConfig& camera,
                 const ScannerConfig& scanner, const SimConfig& sim)
    : world_(trueBin(bin, sim.commissioning), sim.floor_albedo, sim.wall_albedo),
      frames_(trueFrames(frames, sim.commissioning)),
      camera_cfg_(camera),
      sim_(sim),
      scanner_(scanner, sim) {
  const SimCommissioning& c = sim.commissioning;
  if (c.sphere) {
    world_.addSphere({c.sphere_centre_m[0], c.sphere_centre_m[1], c.sphere_centre_m[2]}, c.sphere_radius_m, c.post_radius_m);
  }
  if (c.board) {
    BoardFixture b;
    b.T_B_board = c.board_pose.pose();
    b.corners_x = c.board_corners[0];
    b.corners_y = c.board_corners[1];
    b.square = c.board_square_m;
    world_.addBoard(b);
  }
  seedField(sim.seed);
}

void SimCell::seedField(uint64_t seed) {
  std::lock_guard lock(accuracy_mutex_);
  accuracy_rng_ = Rng(seed ^ 0xACC0ull);
  episodes_.clear();
  const double sigma = sim_.commissioning.robot_accuracy_m;
  episodes_.push_back({std::numeric_limits<int64_t>::min(),
                       {accuracy_rng_.normal(0, sigma), accuracy_rng_.normal(0, sigma), accuracy_rng_.normal(0, sigma)}});
  still_cycles_ = 0;
  have_last_ = false;
}

void SimCell::noteFlange(int64_t t_ns, const Pose& reported) {
  const double sigma = sim_.commissioning.robot_accuracy_m;
  if (sigma <= 0) return;
  std::lock_guard lock(accuracy_mutex_);
  // Moving: faster than about 2 mm/s (an arm that has followed its command may still creep).
  const bool moving = have_last_ && ((reported.translation() - last_.translation()).norm() > 1e-5 ||
                                     Eigen::AngleAxisd(last_.linear().transpose() * reported.linear()).angle() > 1e-5);
  // A motion that starts from rest is made off by a fresh error (the robot's repeatability).
  if (moving && still_cycles_ >= 2) {
    episodes_.push_back({t_ns, {accuracy_rng_.normal(0, sigma), accuracy_rng_.normal(0, sigma), accuracy_rng_.normal(0, sigma)}});
    if (episodes_.size() > 256) episodes_.pop_front();
  }
  still_cycles_ = moving ? 0 : still_cycles_ + 1;
  last_ = reported;
  have_last_ = true;
}

Pose SimCell::trueFlange(int64_t t_ns, const Pose& reported) const {
  if (sim_.commissioning.robot_accuracy_m <= 0) return reported;
  Eigen::Vector3d off = Eigen::Vector3d::Zero();
  {
    std::lock_guard lock(accuracy_mutex_);
    for (auto it = episodes_.rbegin(); it != episodes_.rend(); ++it) {
      if (it->start_ns <= t_ns) {
        off = it->offset;
        break;
      }
    }
  }
  Pose out = reported;
  out.translation() += off;
  return out;
}

int SimCell::generate(uint64_t seed) {
  std::lock_guard lock(mutex_);
  seedField(seed);
  return SceneGenerator(sim_).generate(world_, seed);
}

const SimCameraModel& SimCell::camera() const {
  std::call_once(camera_once_, [this] {
    const CameraIntrinsics& k = sim_.commissioning.true_intrinsics ? sim_.commissioning.intrinsics.k : camera_cfg_.intrinsics.k;
    camera_ = std::make_unique<SimCameraModel>(k, sim_);
  });
  return *camera_;
}

GraspOutcome SimCell::grasp(const Pose& T_B_T, const GripperGeometry& g, Rng& rng,
                            std::vector<int>* nudged) {
  std::lock_guard lock(mutex_);
  GraspOutcome out = evaluateGrasp(world_, T_B_T, g, sim_);
  if (out.result == GraspResult::Ok) {
    std::vector<int> moved = liftObject(world_, out.object, sim_, rng);
    if (nudged) *nudged = std::move(moved);
  }
  return out;
}

}  // namespace cell::sim

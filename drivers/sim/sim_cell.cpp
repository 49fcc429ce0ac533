#include "drivers/sim/sim_cell.h"

namespace cell::sim {

SimCell::SimCell(const BinGeometry& bin, const FramesConfig& frames, const CameraConfig& camera,
                 const ScannerConfig& scanner, const SimConfig& sim)
    : world_(bin, sim.floor_albedo, sim.wall_albedo),
      frames_(frames),
      camera_cfg_(camera),
      sim_(sim),
      scanner_(scanner, sim) {
  world_.setObjectAlbedo(Material::DarkMatte, sim.dark_matte.albedo);
  world_.setObjectAlbedo(Material::WhiteGlossy, sim.white_glossy.albedo);
  world_.setObjectAlbedo(Material::Transparent, sim.transparent.albedo);
  world_.setObjectAlbedo(Material::Metal, sim.metal.albedo);
}

int SimCell::generate(uint64_t seed) {
  std::lock_guard<std::mutex> lock(mutex_);
  return SceneGenerator(sim_).generate(world_, seed);
}

const SimCameraModel& SimCell::camera() const {
  std::call_once(camera_once_, [this] {
    camera_ = std::make_unique<SimCameraModel>(camera_cfg_.intrinsics.k, sim_);
  });
  return *camera_;
}

GraspOutcome SimCell::grasp(const Pose& T_B_T, const GripperGeometry& g, Rng& rng,
                            std::vector<int>* nudged) {
  std::lock_guard<std::mutex> lock(mutex_);
  GraspOutcome out = evaluateGrasp(world_, T_B_T, g, sim_);
  if (out.result == GraspResult::Ok) {
    std::vector<int> moved = liftObject(world_, out.object, sim_, rng);
    if (nudged) *nudged = std::move(moved);
  }
  return out;
}

}  // namespace cell::sim

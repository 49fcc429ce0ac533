#include "controller/sim_rig.h"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

namespace cell {

SimRig::SimRig(const CellConfig& cfg) : cfg_(cfg) {
  if (cfg.sim.lockstep) {
    vclock_ = std::make_unique<ManualClock>(1'000'000'000);
    clock_ = vclock_.get();
  } else {
    clock_ = &steadyClock();
  }
  cell_ = std::make_unique<sim::SimCell>(cfg.bin, cfg.frames, cfg.camera, cfg.scanner, cfg.sim);
  RsiConfig rc = cfg.rsi;
  rc.robot_address = "127.0.0.1";  // the simulated robot is on loopback
  rc.listen_address = "127.0.0.1";
  endpoint_ = std::make_unique<rsi::RsiEndpoint>(rc, *clock_);
  robot_link_ = std::make_unique<RsiRobot>(*endpoint_);
}

SimRig::~SimRig() { stop(); }

void SimRig::start(uint64_t seed) {
  objects_total_ = cell_->generate(seed);
  grasp_rng_ = Rng(seed ^ 0xC0FFEEull);
  endpoint_->start();
  SimRobotConfig rc = cfg_.sim_robot;
  rc.target_address = "127.0.0.1";
  rc.target_port = endpoint_->port();
  rc.cycle_ms = cfg_.rsi.cycle_ms;
  robot_ = std::make_unique<rsi::SimRobotController>(rc, cfg_.rsi, vclock_.get());
  // The physical tool may differ from its calibration (injected error).
  const auto& e = cfg_.sim.tool_offset_error_m;
  const Pose T_E_T = cfg_.frames.T_E_T.pose() * Eigen::Translation3d(e[0], e[1], e[2]);
  const sim::GripperGeometry g{cfg_.gripper.rod_radius_m, cfg_.gripper.rod_length_m};
  // The sensors, the cup and the rod are where the flange really is (sim.commissioning's
  // robot_accuracy_m), the controller sees the reported pose.
  robot_->setVacuumFn([this, T_E_T, g](bool on, const Pose& reported) {
    const Pose T_B_E = cell_->trueFlange(clock_->nowNs(), reported);
    if (!on) {  // released: the part (if any) is placed
      std::lock_guard lock(mutex_);
      held_.reset();
      return false;
    }
    std::vector<int> nudged;
    const auto out = cell_->grasp(T_B_E * T_E_T, g, grasp_rng_, &nudged);
    std::lock_guard lock(mutex_);
    if (out.result == sim::GraspResult::Ok) {
      ++counters_.grasps_ok;
      counters_.nudged += nudged.size();
      {
        std::lock_guard world_lock(cell_->mutex());
        held_ = sim::holdPart(cell_->world(), out.object, T_B_E * T_E_T);
      }
      return true;
    }
    ++counters_.grasps_failed;
    if (out.result == sim::GraspResult::RodHitsWall) ++counters_.wall_collisions;
    if (out.result == sim::GraspResult::RodHitsObject) ++counters_.object_collisions;
    if (out.object >= 0) {
      const sim::SimObject& o = cell_->world().objects()[static_cast<std::size_t>(out.object)];
      const Eigen::Vector3d cup_O = o.T_B_O.inverse() * (T_B_E * T_E_T).translation();
      const Eigen::Vector3d c = o.T_B_O.translation();
      spdlog::debug(
          "sim: grasp refused: {} (distance {:.1f} mm, angle {:.1f} deg; object {} r {:.1f} mm, length {:.0f} mm, "
          "centre {:.4f} {:.4f} {:.4f}, axis {:.3f} {:.3f} {:.3f}; cup at axial {:.1f} mm, radial {:.1f} mm)",
          sim::toString(out.result), out.distance_m * 1e3, out.angle_deg, out.object, o.radius * 1e3, o.length * 1e3,
          c.x(), c.y(), c.z(), o.axis().x(), o.axis().y(), o.axis().z(), cup_O.z() * 1e3,
          cup_O.head<2>().norm() * 1e3);
      if (out.hit_object >= 0) {
        const sim::SimObject& h = cell_->world().objects()[static_cast<std::size_t>(out.hit_object)];
        const Eigen::Vector3d hc = h.T_B_O.translation();
        spdlog::debug("sim: the rod touches object {} (r {:.1f} mm, length {:.0f} mm, centre {:.4f} {:.4f} {:.4f}) "
                      "{:.0f} mm from the cup",
                      out.hit_object, h.radius * 1e3, h.length * 1e3, hc.x(), hc.y(), hc.z(), out.hit_along_m * 1e3);
      }
    } else {
      spdlog::debug("sim: grasp refused: {} (distance {:.1f} mm)", sim::toString(out.result), out.distance_m * 1e3);
    }
    return false;
  });
  // The arm's whole path, each cycle: the rod and a held part against the walls (the walls
  // never move, so the world is read without its lock).
  robot_->setMotionFn([this, T_E_T, g](const Pose& reported) {
    const int64_t now = clock_->nowNs();
    cell_->noteFlange(now, reported);
    const Pose T_B_E = cell_->trueFlange(now, reported);
    std::lock_guard lock(mutex_);
    const bool hit = sim::transitHitsWall(cell_->world(), T_B_E * T_E_T, g, held_ ? &*held_ : nullptr);
    if (hit && !in_wall_) {
      ++counters_.transit_collisions;
      const Eigen::Vector3d p = (T_B_E * T_E_T).translation();
      if (held_) {
        const sim::SimObject& o = cell_->world().objects()[static_cast<std::size_t>(held_->object)];
        const Eigen::Vector3d c = T_B_E * T_E_T * held_->centre_T;
        spdlog::warn("sim: the held part (object {}, r {:.1f} mm, length {:.0f} mm, centre at {:.3f} {:.3f} {:.3f}) or the rod "
                     "hit a bin wall on the way (cup at {:.3f} {:.3f} {:.3f})",
                     held_->object, o.radius * 1e3, o.length * 1e3, c.x(), c.y(), c.z(), p.x(), p.y(), p.z());
      } else {
        spdlog::warn("sim: the rod hit a bin wall on the way (cup at {:.3f} {:.3f} {:.3f})", p.x(), p.y(), p.z());
      }
    }
    in_wall_ = hit;
  });
  auto flange = [this](int64_t t) { return cell_->trueFlange(t, robot_->flangeAt(t)); };
  scanner_ = std::make_unique<MockScanner>(*cell_, cfg_.scanner, flange, *clock_, seed ^ 0x5CA11ull);
  camera_ = std::make_unique<MockCamera>(*cell_, cfg_.camera, flange, *clock_, seed ^ 0xCA3Eull);
  robot_->start();
}

void SimRig::stop() {
  if (robot_) {
    robot_->shutdown();
    robot_->join();
  }
  if (endpoint_) endpoint_->stop();
}

CellDevices SimRig::devices() { return {robot_link_.get(), camera_.get(), scanner_.get(), clock_}; }

void SimRig::report(nlohmann::json& j) {
  const auto rc = counters();
  int remaining = 0;
  {
    std::lock_guard lock(cell_->mutex());
    remaining = cell_->world().presentCount();
  }
  j["objects_total"] = objects_total_;
  j["wall_collisions"] = rc.wall_collisions;
  j["transit_collisions"] = rc.transit_collisions;
  j["object_collisions"] = rc.object_collisions;
  j["bin_empty"] = remaining == 0;
  j["remaining_objects"] = remaining;
  if (robot_) {
    j["robot_stop"] = rsi::toString(robot_->stopReason());
    j["rsi_late_answers"] = robot_->stats().late;
  }
}

std::string SimRig::describe() const {
  return "sim: " + std::to_string(objects_total_) + " objects in the bin, RSI port " + std::to_string(endpoint_->port()) +
         " (" + endpoint_->schedulingReport() + "), " + (cfg_.sim.lockstep ? "lockstep" : "real") + " time";
}

SimRigCounters SimRig::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

}  // namespace cell

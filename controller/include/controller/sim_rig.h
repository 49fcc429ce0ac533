#pragma once
// The simulated cell, wired for the controller: one SimCell world shared by the mock scanner
// and camera, the simulated robot controller talking RSI to the real endpoint over UDP
// loopback, its vacuum output driving the simulated grasp, and the clock (real or lockstep).
#include <memory>
#include <optional>

#include "common/pi_mutex.h"
#include "controller/cell_config.h"
#include "controller/cell_rig.h"
#include "kuka_rsi/rsi_endpoint.h"
#include "controller/devices.h"
#include "drivers/mock/mock_sensors.h"
#include "kuka_rsi/sim_robot.h"
#include "drivers/sim/grasp.h"

namespace cell {

struct SimRigCounters {
  uint64_t grasps_ok = 0;
  uint64_t grasps_failed = 0;
  uint64_t wall_collisions = 0;   ///< grasps refused because the rod hit a wall
  uint64_t object_collisions = 0;
  uint64_t transit_collisions = 0;  ///< times the rod or a held part went into a wall on the way
  uint64_t nudged = 0;
};

class SimRig : public CellRig {
 public:
  explicit SimRig(const CellConfig& cfg);
  ~SimRig() override;
  /// Generate the pile, start the endpoint and the simulated robot. Throws on setup errors.
  void start(uint64_t seed) override;
  void stop() override;
  CellDevices devices() override;
  sim::SimCell& cell() { return *cell_; }
  rsi::SimRobotController& robot() { return *robot_; }
  rsi::RsiEndpoint& endpoint() override { return *endpoint_; }
  const Clock& clock() const override { return *clock_; }
  SimRigCounters counters() const;
  int objectsTotal() const override { return objects_total_; }
  void report(nlohmann::json& summary) override;
  std::string describe() const override;
  MockScanner& scanner() { return *scanner_; }
  MockCamera& camera() { return *camera_; }

 private:
  CellConfig cfg_;
  std::unique_ptr<ManualClock> vclock_;
  const Clock* clock_ = nullptr;
  std::unique_ptr<sim::SimCell> cell_;
  std::unique_ptr<rsi::RsiEndpoint> endpoint_;
  std::unique_ptr<RsiRobot> robot_link_;  ///< the endpoint as the controller's Robot
  std::unique_ptr<rsi::SimRobotController> robot_;
  std::unique_ptr<MockScanner> scanner_;
  std::unique_ptr<MockCamera> camera_;
  mutable PiMutex mutex_;
  SimRigCounters counters_;
  std::optional<sim::HeldPart> held_;  ///< the part on the cup (guarded by mutex_)
  bool in_wall_ = false;
  Rng grasp_rng_{1};
  int objects_total_ = 0;
};

}  // namespace cell

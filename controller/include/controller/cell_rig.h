#pragma once
// What the daemon runs on: the simulated cell (SimRig) or the real one (HardwareRig). Either
// provides the controller's devices, the robot link and the clock, and says what it knows of
// the run for the summary.
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "controller/cell_config.h"
#include "controller/devices.h"

namespace cell {

class CellRig {
 public:
  virtual ~CellRig() = default;
  /// Bring the devices up (the RSI endpoint starts listening). Throws on setup errors.
  virtual void start(uint64_t seed) = 0;
  virtual void stop() = 0;
  virtual CellDevices devices() = 0;
  virtual rsi::RsiEndpoint& endpoint() = 0;
  virtual const Clock& clock() const = 0;
  /// Objects in the bin when known (the simulation), else -1.
  virtual int objectsTotal() const = 0;
  /// Rig-specific figures for the run summary (objects left, collisions, robot stop, ...).
  virtual void report(nlohmann::json& summary) = 0;
  /// One line for the log: what runs and where.
  virtual std::string describe() const = 0;
};

/// The rig the configuration asks for: camera/scanner backends sim -> SimRig, aravis and
/// scancontrol -> HardwareRig (when built with Aravis). Throws ConfigError for a mixture or a
/// backend this build does not have.
std::unique_ptr<CellRig> makeRig(const CellConfig& cfg);
/// The same checks without building anything (cell-controller --check-config).
void checkRigBackends(const CellConfig& cfg);

}  // namespace cell

#include "controller/hardware_rig.h"

#include <nlohmann/json.hpp>

namespace cell {

HardwareRig::HardwareRig(const CellConfig& cfg) : cfg_(cfg) {
  endpoint_ = std::make_unique<rsi::RsiEndpoint>(cfg.rsi, steadyClock());
  robot_link_ = std::make_unique<RsiRobot>(*endpoint_);
  camera_ = std::make_unique<AravisCamera>(cfg.camera);
  scanner_ = std::make_unique<ScanControlScanner>(cfg.scanner);
}

HardwareRig::~HardwareRig() { stop(); }

void HardwareRig::start(uint64_t) {
  endpoint_->start();  // the sensors are opened by the controller (Init), which reports failures
}

void HardwareRig::stop() {
  if (camera_) camera_->close();
  if (scanner_) scanner_->close();
  if (endpoint_) endpoint_->stop();
}

CellDevices HardwareRig::devices() { return {robot_link_.get(), camera_.get(), scanner_.get(), &steadyClock()}; }

void HardwareRig::report(nlohmann::json& j) {
  const auto c = camera_->counters();
  const auto s = scanner_->counters();
  j["camera"] = {{"frames", c.frames}, {"dropped", c.dropped}, {"timeouts", c.timeouts}, {"reconnects", c.reconnects},
                 {"last_error", camera_->lastError()}};
  j["scanner"] = {{"profiles", s.profiles}, {"lost", s.lost}, {"timeouts", s.timeouts}, {"corrupt", s.corrupt},
                  {"last_error", scanner_->lastError()}};
}

std::string HardwareRig::describe() const {
  return "cell: robot " + cfg_.rsi.robot_address + " (RSI " + cfg_.rsi.listen_address + ":" + std::to_string(endpoint_->port()) +
         ", " + endpoint_->schedulingReport() + "), camera " + cfg_.camera.address + ", scanner " + cfg_.scanner.address;
}

}  // namespace cell

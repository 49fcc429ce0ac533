#pragma once
// The real cell: the RSI endpoint for the KUKA controller on the robot network, the GigE
// camera and the scanCONTROL scanner through Aravis, the steady clock.
#include <memory>

#include "controller/cell_rig.h"
#include "kuka_rsi/rsi_endpoint.h"
#include "drivers/aravis/aravis_camera.h"
#include "drivers/aravis/scancontrol.h"

namespace cell {

class HardwareRig : public CellRig {
 public:
  explicit HardwareRig(const CellConfig& cfg);
  ~HardwareRig() override;
  void start(uint64_t seed) override;
  void stop() override;
  CellDevices devices() override;
  rsi::RsiEndpoint& endpoint() override { return *endpoint_; }
  const Clock& clock() const override { return steadyClock(); }
  int objectsTotal() const override { return -1; }
  void report(nlohmann::json& summary) override;
  std::string describe() const override;

 private:
  CellConfig cfg_;
  std::unique_ptr<rsi::RsiEndpoint> endpoint_;
  std::unique_ptr<RsiRobot> robot_link_;  ///< the endpoint as the controller's Robot
  std::unique_ptr<AravisCamera> camera_;
  std::unique_ptr<ScanControlScanner> scanner_;
};

}  // namespace cell

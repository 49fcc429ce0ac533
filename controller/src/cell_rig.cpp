#include "controller/cell_rig.h"

#include "controller/sim_rig.h"
#ifdef BINCELL_WITH_ARAVIS
#include "controller/hardware_rig.h"
#endif

namespace cell {

void checkRigBackends(const CellConfig& cfg) {
  const bool sim_cam = cfg.camera.backend == CameraBackend::Sim, sim_scan = cfg.scanner.backend == ScannerBackend::Sim;
  if (sim_cam != sim_scan)
    throw ConfigError(std::string("camera.backend '") + toString(cfg.camera.backend) + "' and scanner.backend '" + toString(cfg.scanner.backend) +
                      "': both simulated (sim) or both real (aravis with scancontrol)");
#ifndef BINCELL_WITH_ARAVIS
  if (!sim_cam) throw ConfigError("this build has no Aravis drivers (WITH_ARAVIS=OFF): camera.backend aravis is not available");
#endif
}

std::unique_ptr<CellRig> makeRig(const CellConfig& cfg) {
  checkRigBackends(cfg);
  if (cfg.camera.backend == CameraBackend::Sim) return std::make_unique<SimRig>(cfg);
#ifdef BINCELL_WITH_ARAVIS
  return std::make_unique<HardwareRig>(cfg);
#else
  return nullptr;  // unreachable: checkRigBackends threw
#endif
}

}  // namespace cell

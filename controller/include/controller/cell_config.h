#pragma once
// The whole configuration of a cell: one struct per module, assembled here.
#include "common/config_types.h"
#include "common/logging.h"
#include "controller/calibration_config.h"
#include "controller/controller_config.h"
#include "controller/hmi_config.h"
#include "controller/scan_plan.h"
#include "controller/telemetry.h"
#include "drivers/config.h"
#include "kuka_rsi/config.h"
#include "perception/config.h"

namespace cell {

struct CellConfig {
  LoggingConfig logging;
  FramesConfig frames;
  BinGeometry bin;
  CameraConfig camera;
  ScannerConfig scanner;
  SimConfig sim;
  ScanConfig scan;
  perception::PerceptionConfig perception;
  RsiConfig rsi;
  SimRobotConfig sim_robot;
  GripperConfig gripper;
  ControllerConfig controller;
  TelemetryConfig telemetry;
  CalibrationConfig calibration;
  HmiConfig hmi;

  template <class V>
  void visit(V& v) {
    v("logging", logging);
    v("frames", frames);
    v("bin", bin);
    v("camera", camera);
    v("scanner", scanner);
    v("sim", sim);
    v("scan", scan);
    v("perception", perception);
    v("rsi", rsi);
    v("sim_robot", sim_robot);
    v("gripper", gripper);
    v("controller", controller);
    v("telemetry", telemetry);
    v("calibration", calibration);
    v("hmi", hmi);
  }
  /// Cross-key checks that one key's range cannot express. Throws ConfigError.
  void validate() const {
    scanner.validate();
    rsi.validate();
  }
};

}  // namespace cell

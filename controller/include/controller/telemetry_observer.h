#pragma once
// Publishing the controller's events as LCM telemetry (state transitions, picks, detections
// with perception timings) and the RSI health.
#include <memory>

#include "common/camera_model.h"
#include "controller/cell_controller.h"
#include "controller/telemetry.h"
#include "kuka_rsi/rsi_endpoint.h"

namespace cell {

/// An observer that publishes to `tm` and then calls `next` (may be empty). `camera` is the
/// camera model the views are taken with (published with them, scaled).
CellObserver telemetryObserver(Telemetry& tm, int objects, CellObserver next = {}, const CameraIntrinsics& camera = {});
/// Forward warnings and errors of the process log to `tm` as events (EVENT channel) until the
/// returned guard is destroyed.
std::shared_ptr<void> forwardLogEvents(Telemetry& tm);
/// Publish one RSI health message.
void publishRsiHealth(Telemetry& tm, const rsi::RsiEndpoint& ep);
/// One STATE message (on each transition, and repeated about every second by the daemon so
/// that a monitor started at any moment sees the state, and one that hears nothing knows).
void publishState(Telemetry& tm, const std::string& state, const std::string& previous, const std::string& why, int picked,
                  int objects);

}  // namespace cell

#pragma once
// Publishing the controller's events as LCM telemetry (state transitions, picks, detections
// with perception timings) and the RSI health.
#include "controller/cell_controller.h"
#include "controller/telemetry.h"
#include "kuka_rsi/rsi_endpoint.h"

namespace cell {

/// An observer that publishes to `tm` and then calls `next` (may be empty).
CellObserver telemetryObserver(Telemetry& tm, int objects, CellObserver next = {});
/// Publish one RSI health message.
void publishRsiHealth(Telemetry& tm, const rsi::RsiEndpoint& ep);

}  // namespace cell

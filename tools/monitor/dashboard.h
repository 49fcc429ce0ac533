#pragma once
// cell-monitor's screen as text lines (the terminal drawing is the program's; the content is
// here so that it can be tested): state, the last pick, picks per hour and cycle time, the RSI
// link, perception, detections and events, and when the telemetry has gone silent for longer
// than `stale_after_s`, a line that says so and since when (the rest is then the last word).
#include <cstdint>
#include <ctime>
#include <string>
#include <vector>

#include "monitor/telemetry_model.h"

namespace cell::monitor {

struct DashLine {
  enum Style { Plain, Bold, Alarm };
  std::string text;
  Style style = Plain;
};

/// `now`: the reader's steady clock [ns] (the one passed to TelemetryModel::feed); `wall_now`
/// for the "since HH:MM:SS" of a silence.
std::vector<DashLine> dashboard(const TelemetryModel& m, const std::string& url, int64_t now, std::time_t wall_now,
                                double stale_after_s, bool all_events);

}  // namespace cell::monitor

#pragma once
// What the monitoring tools know of the cell: every telemetry message decoded and folded into
// one state (latest status, pick history, RSI history, last view, cloud and events). Fed from
// the live bus (cell-monitor, cell-snapshot) or from an LCM log (cell-replay, cell-snapshot).
#include <array>
#include <cstdint>
#include <deque>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace cell::monitor {

struct PickRow {
  int64_t utime = 0;
  bool success = false;
  std::string kind;
  std::array<double, 3> centroid{}, normal{};
  double radius_m = 0;
  int attempts = 0;
  double pick_s = 0;
};

struct DetectionRow {
  std::string kind;
  std::array<double, 3> centroid{}, axis{}, normal{};
  double radius_m = 0, length_m = 0;
  bool graspable = false;
  std::array<double, 9> centroid_cov{};  ///< row-major, zeros when the estimate has none
  std::string refusal;                   ///< why it is not graspable ("" when it is)
};

struct RsiSample {
  int64_t utime = 0;
  bool link_up = false;
  int64_t packets = 0, answered = 0, late_seen = 0, parse_errors = 0;
  int64_t standby_answered = 0, covered = 0, duplicates = 0, ipoc_gaps = 0, link_losses = 0, send_errors = 0;
  double max_reply_us = 0;
  double p99_reply_us = 0;  ///< from the histogram (upper bin edge)
  std::array<int64_t, 16> hist{};
};

struct View {
  int64_t utime = 0;
  int width = 0, height = 0, scale = 1;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> dist{};
  std::array<double, 16> T_B_C{};
  std::vector<uint8_t> data;
};

struct CloudPoints {
  int64_t utime = 0;
  std::vector<float> x, y, z;
  std::vector<int16_t> label;
  int total = 0;
};

struct Event {
  int64_t utime = 0;
  std::string level, text;
};

class TelemetryModel {
 public:
  explicit TelemetryModel(std::string prefix = "BINCELL_") : prefix_(std::move(prefix)) {}
  /// Decode one message; false when the channel is not ours or the bytes do not decode.
  /// `rx_ns`: when it arrived on the reader's own clock (0: not known, e.g. from a log).
  bool feed(const std::string& channel, const void* data, int size, int64_t rx_ns = 0);
  /// Seconds since the last message of ours arrived, by the reader's clock at `now_ns`
  /// (negative when nothing has arrived yet).
  double silenceS(int64_t now_ns) const { return last_rx_ns < 0 ? -1.0 : static_cast<double>(now_ns - last_rx_ns) * 1e-9; }
  /// Picks per hour over the last (up to) 10 successful picks, by their stamps; 0 with fewer than 2.
  double picksPerHour() const;
  /// Median time between successful picks [s] (0 with fewer than 2).
  double cycleSMedian() const;

  // Latest status.
  std::string state = "unknown", previous, why;
  int64_t state_since_utime = 0, last_utime = 0;
  int64_t last_rx_ns = -1;  ///< the reader's clock when the last message arrived
  int picked = 0, objects = 0;
  std::vector<PickRow> picks;
  std::vector<DetectionRow> detections;
  std::vector<std::pair<std::string, double>> stage_ms;
  std::vector<RsiSample> rsi;
  /// The most RSI samples kept (the oldest dropped; 0 = all): a long-running reader bounds it.
  std::size_t max_rsi = 0;
  std::vector<Event> events;   ///< warnings, errors, faults and failed picks, oldest first
  View view;
  CloudPoints cloud;
  std::map<std::string, uint64_t> counts;  ///< messages per type
  uint64_t undecodable = 0;

  bool has(const char* type) const { return counts.count(type) > 0; }
  /// STATE and RSI seen: what a status needs (the daemon repeats both every second or so;
  /// detections come after a scan and are included when seen).
  bool fullStatus() const { return has("STATE") && has("RSI"); }
  /// The status; with `now_ns` (the reader's clock) also how long the telemetry has been silent.
  nlohmann::json statusJson(int64_t now_ns = 0) const;
  nlohmann::json summaryJson() const;

 private:
  std::string prefix_;
};

/// Upper edge [us] of the histogram bin holding the p-quantile (bin i: [2^i, 2^(i+1)) us).
double histQuantileUs(const std::array<int64_t, 16>& hist, double p);

}  // namespace cell::monitor

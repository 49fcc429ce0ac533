#pragma once
// One cell as the HMI sees it: its LCM telemetry folded into the monitoring tools' model, the
// state transitions in the order they arrived, and the page's JSON and pictures made from it.
// The LCM thread feeds it; the HTTP threads read it (one mutex: nothing here is real-time).
#include <atomic>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "monitor/telemetry_model.h"

namespace lcm {
class LCM;
}

namespace cell::hmi {

struct Transition {
  uint64_t seq = 0;
  std::string state, previous, why;
  int64_t wall_ms = 0;  ///< when the HMI saw it
};

class CellFeed {
 public:
  CellFeed(std::string name, std::string lcm_url, std::string prefix, std::string control_socket);
  ~CellFeed();
  CellFeed(const CellFeed&) = delete;
  CellFeed& operator=(const CellFeed&) = delete;

  /// Open LCM and start the receiving thread; throws std::runtime_error naming the URL.
  void start();
  void stop();

  /// One message (from the LCM thread, or a test), received at `wall_ms` (the wall clock).
  void feed(const std::string& channel, const void* data, int size, int64_t wall_ms);

  /// Changes with every message that changed something the page shows.
  uint64_t version() const { return version_.load(); }
  /// The page's JSON for this cell at `now_wall_ms`. Transitions after `since_seq` only.
  nlohmann::json payload(int64_t now_wall_ms, uint64_t since_seq = 0) const;
  /// "camera" (the view with the detections drawn) or "top" (the last scan by region) as JPEG;
  /// false when there is none yet. Drawn once per change of what they show.
  bool picture(const std::string& which, std::vector<uint8_t>& image) const;

  const std::string& name() const { return name_; }
  const std::string& controlSocket() const { return socket_; }
  const std::string& lcmUrl() const { return url_; }

 private:
  void run();
  std::string name_, url_, prefix_, socket_;
  mutable std::mutex mu_;
  monitor::TelemetryModel model_;
  std::deque<Transition> transitions_;
  uint64_t seq_ = 0;
  std::string last_state_;
  int64_t state_seen_ms_ = 0, last_rx_ms_ = 0;
  uint64_t view_version_ = 0, cloud_version_ = 0, messages_ = 0;
  std::atomic<uint64_t> version_{0};
  struct Drawn {
    uint64_t version = ~0ull;
    std::vector<uint8_t> image;
  };
  mutable std::map<std::string, Drawn> drawn_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

/// Wall clock [ms since the epoch].
int64_t wallMs();

}  // namespace cell::hmi

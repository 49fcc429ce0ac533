#pragma once
// Telemetry over LCM: the controller thread enqueues encoded messages into a bounded queue;
// a telemetry thread drains it to LCM. When the queue is full the message is dropped and
// counted, never waited for. LCM is telemetry only: nothing is ever received from it.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lcm {
class LCM;
}

namespace cell {

struct TelemetryConfig {
  std::string lcm_url = "udpm://239.255.76.67:7667?ttl=1";  ///< "" disables; memq:// keeps it in the process (tests)
  int queue_capacity = 512;
  std::string channel_prefix = "BINCELL_";
  int view_scale = 4;          ///< camera views are published downscaled by this factor
  int cloud_max_points = 20000;  ///< the published cloud is subsampled to at most this
  template <class V>
  void visit(V& v) {
    v("lcm_url", lcm_url);
    v("queue_capacity", queue_capacity, 1, 1000000);
    v("channel_prefix", channel_prefix);
    v("view_scale", view_scale, 1, 16);
    v("cloud_max_points", cloud_max_points, 100, 1000000);
  }
};

class Telemetry {
 public:
  /// Throws std::runtime_error when the LCM URL cannot be opened.
  explicit Telemetry(const TelemetryConfig& cfg);
  ~Telemetry();
  /// Queue an encoded message for `channel` (prefix added). Never blocks; false if dropped.
  bool publish(const std::string& channel, std::vector<uint8_t> bytes);
  /// Encode an lcm-gen message and queue it.
  template <class Msg>
  bool publishMsg(const std::string& channel, const Msg& m) {
    std::vector<uint8_t> buf(static_cast<std::size_t>(m.getEncodedSize()));
    m.encode(buf.data(), 0, static_cast<int>(buf.size()));
    return publish(channel, std::move(buf));
  }
  uint64_t dropped() const { return dropped_.load(); }
  uint64_t sent() const { return sent_.load(); }
  bool enabled() const { return lcm_ != nullptr; }
  const TelemetryConfig& config() const { return cfg_; }
  /// The bus itself, for in-process subscribers (memq:// in tests and tools).
  lcm::LCM* bus() { return lcm_.get(); }

 private:
  void run();
  TelemetryConfig cfg_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::pair<std::string, std::vector<uint8_t>>> queue_;
  std::atomic<bool> running_{true};
  std::atomic<uint64_t> dropped_{0};
  std::atomic<uint64_t> sent_{0};
  std::thread thread_;
};

}  // namespace cell

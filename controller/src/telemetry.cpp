#include "controller/telemetry.h"

#include <lcm/lcm-cpp.hpp>
#include <stdexcept>

namespace cell {

Telemetry::Telemetry(const TelemetryConfig& cfg) : cfg_(cfg) {
  if (cfg.lcm_url.empty()) return;
  lcm_ = std::make_unique<lcm::LCM>(cfg.lcm_url);
  if (!lcm_->good()) throw std::runtime_error("telemetry.lcm_url: cannot open LCM at '" + cfg.lcm_url + "'");
  thread_ = std::thread([this] { run(); });
}

Telemetry::~Telemetry() {
  running_.store(false);
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool Telemetry::publish(const std::string& channel, std::vector<uint8_t> bytes) {
  if (!lcm_) return false;
  {
    // The telemetry thread holds the lock only to take one message (never while it publishes),
    // so the publisher waits for it at most that long; a full queue drops and counts.
    std::lock_guard<std::mutex> lock(mutex_);
    if (queue_.size() >= static_cast<std::size_t>(cfg_.queue_capacity)) {
      dropped_.fetch_add(1);
      return false;
    }
    queue_.emplace_back(cfg_.channel_prefix + channel, std::move(bytes));
  }
  cv_.notify_one();
  return true;
}

void Telemetry::run() {
  while (true) {
    std::pair<std::string, std::vector<uint8_t>> item;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait_for(lock, std::chrono::milliseconds(100), [&] { return !queue_.empty() || !running_.load(); });
      if (queue_.empty()) {
        if (!running_.load()) return;
        continue;
      }
      item = std::move(queue_.front());
      queue_.pop_front();
    }
    lcm_->publish(item.first, item.second.data(), static_cast<unsigned>(item.second.size()));
    sent_.fetch_add(1);
  }
}

}  // namespace cell

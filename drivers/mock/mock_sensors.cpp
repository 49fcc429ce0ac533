#include "drivers/mock/mock_sensors.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>

namespace cell {

namespace {
constexpr int64_t kMs = 1'000'000;

// A disconnected device comes back reconnect_after_ms after it went away; until then every
// call reports Disconnected.
bool stillDisconnected(int64_t& since_ns, const SensorFaults& f, const Clock& clock) {
  if (since_ns < 0) return false;
  if (clock.nowNs() - since_ns < f.reconnect_after_ms * kMs) return true;
  since_ns = -1;
  return false;
}
}  // namespace

MockScanner::MockScanner(sim::SimCell& cell, const ScannerConfig& cfg, sim::FlangePoseFn flange,
                         const Clock& clock, uint64_t seed)
    : cell_(cell), cfg_(cfg), flange_(std::move(flange)), clock_(clock), rng_(seed),
      faults_(cell.config().scanner_faults) {}

DriverStatus MockScanner::open() {
  if (stillDisconnected(disconnected_at_ns_, faults_, clock_)) return DriverStatus::Disconnected;
  open_ = true;
  last_.resize(static_cast<std::size_t>(cfg_.points_per_profile));
  return DriverStatus::Ok;
}

DriverStatus MockScanner::start() {
  if (!open_) return DriverStatus::NotOpen;
  if (stillDisconnected(disconnected_at_ns_, faults_, clock_)) return DriverStatus::Disconnected;
  started_ = true;
  // The counter keeps running across restarts, like the sensor's free-running counter; the
  // next profile is due now.
  start_ns_ = clock_.nowNs() - static_cast<int64_t>(next_index_) * static_cast<int64_t>(1e9 / cfg_.rate_hz);
  return DriverStatus::Ok;
}

DriverStatus MockScanner::stop() {
  if (!open_) return DriverStatus::NotOpen;
  started_ = false;
  return DriverStatus::Ok;
}

DriverStatus MockScanner::grab(Profile& out, int timeout_ms) {
  if (!open_) return DriverStatus::NotOpen;
  if (stillDisconnected(disconnected_at_ns_, faults_, clock_)) return DriverStatus::Disconnected;
  if (!started_) return DriverStatus::NotStarted;
  if (faults_.disconnect_after >= 0 && delivered_ >= static_cast<uint64_t>(faults_.disconnect_after)) {
    disconnected_at_ns_ = clock_.nowNs();
    faults_.disconnect_after = -1;  // one disconnect per configuration
    started_ = false;
    return DriverStatus::Disconnected;
  }
  const auto period_ns = static_cast<int64_t>(1e9 / cfg_.rate_hz);
  const int64_t deadline = clock_.nowNs() + timeout_ms * kMs;
  if (faults_.timeout_probability > 0 && rng_.bernoulli(faults_.timeout_probability)) {
    clock_.sleepUntilNs(deadline);
    ++counters_.timeouts;
    return DriverStatus::Timeout;
  }
  if (delivered_ > 0 && faults_.duplicate_probability > 0 && rng_.bernoulli(faults_.duplicate_probability)) {
    out = last_;
    ++delivered_;
    ++counters_.duplicates;
    return DriverStatus::Ok;
  }
  // Lost profiles: the counter advances, nothing is delivered.
  while (faults_.drop_probability > 0 && rng_.bernoulli(faults_.drop_probability)) {
    ++next_index_;
    ++counters_.lost;
  }
  const int64_t stamp = start_ns_ + static_cast<int64_t>(next_index_) * period_ns;
  if (stamp > deadline) {
    clock_.sleepUntilNs(deadline);
    ++counters_.timeouts;
    return DriverStatus::Timeout;
  }
  // Wait for the profile's time; a clock that stops for good (a dead simulated robot) is a
  // timeout. Not sooner: in lockstep a busy machine slows virtual time down, and a timeout of
  // something that did happen would change what the run does.
  const auto real_deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(std::max(timeout_ms, 10000));
  while (clock_.nowNs() < stamp) {
    clock_.sleepUntilNs(stamp);
    if (std::chrono::steady_clock::now() > real_deadline) {
      ++counters_.timeouts;
      return DriverStatus::Timeout;
    }
  }
  const Pose T_B_L = flange_(stamp) * cell_.frames().T_E_L.pose();
  {
    std::lock_guard lock(cell_.mutex());
    cell_.scanner().render(cell_.world(), T_B_L, rng_, out);
  }
  out.counter = (static_cast<uint32_t>(next_index_) + counter_offset_) & kProfileCounterMask;
  out.stamp_ns = stamp + static_cast<int64_t>(rng_.normal(0.0, faults_.clock_jitter_us * 1e3));
  ++next_index_;
  if (faults_.corrupt_probability > 0 && rng_.bernoulli(faults_.corrupt_probability)) {
    ++counters_.corrupt;
    return DriverStatus::Corrupt;
  }
  ++counters_.profiles;
  ++delivered_;
  last_ = out;
  return DriverStatus::Ok;
}

MockCamera::MockCamera(sim::SimCell& cell, const CameraConfig& cfg, sim::FlangePoseFn flange,
                       const Clock& clock, uint64_t seed)
    : cell_(cell), cfg_(cfg), flange_(std::move(flange)), clock_(clock), rng_(seed),
      faults_(cell.config().camera_faults) {}

DriverStatus MockCamera::open() {
  if (stillDisconnected(disconnected_at_ns_, faults_, clock_)) return DriverStatus::Disconnected;
  open_ = true;
  return DriverStatus::Ok;
}

DriverStatus MockCamera::start() {
  if (!open_) return DriverStatus::NotOpen;
  if (stillDisconnected(disconnected_at_ns_, faults_, clock_)) return DriverStatus::Disconnected;
  started_ = true;
  return DriverStatus::Ok;
}

DriverStatus MockCamera::stop() {
  if (!open_) return DriverStatus::NotOpen;
  started_ = false;
  return DriverStatus::Ok;
}

DriverStatus MockCamera::setExposureUs(double us) {
  if (!open_) return DriverStatus::NotOpen;
  if (!(us >= 1.0 && us <= 1e6)) return DriverStatus::InvalidArgument;
  cfg_.exposure_us = us;
  return DriverStatus::Ok;
}

DriverStatus MockCamera::setGainDb(double db) {
  if (!open_) return DriverStatus::NotOpen;
  if (!(db >= 0.0 && db <= 48.0)) return DriverStatus::InvalidArgument;
  cfg_.gain_db = db;
  return DriverStatus::Ok;
}

DriverStatus MockCamera::setTrigger(TriggerMode mode) {
  if (!open_) return DriverStatus::NotOpen;
  trigger_ = mode;
  return DriverStatus::Ok;
}

DriverStatus MockCamera::grab(Image& out, int timeout_ms) {
  if (!open_) return DriverStatus::NotOpen;
  if (stillDisconnected(disconnected_at_ns_, faults_, clock_)) return DriverStatus::Disconnected;
  if (!started_) return DriverStatus::NotStarted;
  if (faults_.disconnect_after >= 0 && delivered_ >= static_cast<uint64_t>(faults_.disconnect_after)) {
    disconnected_at_ns_ = clock_.nowNs();
    faults_.disconnect_after = -1;
    started_ = false;
    return DriverStatus::Disconnected;
  }
  if (faults_.timeout_probability > 0 && rng_.bernoulli(faults_.timeout_probability)) {
    clock_.sleepUntilNs(clock_.nowNs() + timeout_ms * kMs);
    ++counters_.timeouts;
    return DriverStatus::Timeout;
  }
  if (delivered_ > 0 && faults_.duplicate_probability > 0 && rng_.bernoulli(faults_.duplicate_probability)) {
    out = last_;
    return DriverStatus::Ok;
  }
  while (faults_.drop_probability > 0 && rng_.bernoulli(faults_.drop_probability)) {
    frame_id_ = nextFrameId(frame_id_);
    ++counters_.dropped;
  }
  const int64_t stamp = clock_.nowNs();
  const Pose T_B_C = flange_(stamp) * cell_.frames().T_E_C.pose();
  const sim::SimCameraModel& model = cell_.camera();
  {
    std::lock_guard lock(cell_.mutex());
    model.render(cell_.world(), T_B_C, rng_, out);
  }
  // Exposure and gain scale the rendered levels relative to the configured operating point.
  frame_id_ = nextFrameId(frame_id_);
  out.frame_id = frame_id_;
  out.stamp_ns = stamp + static_cast<int64_t>(rng_.normal(0.0, faults_.clock_jitter_us * 1e3));
  if (faults_.corrupt_probability > 0 && rng_.bernoulli(faults_.corrupt_probability)) {
    ++counters_.corrupt;
    return DriverStatus::Corrupt;
  }
  ++counters_.frames;
  ++delivered_;
  last_ = out;
  return DriverStatus::Ok;
}

}  // namespace cell

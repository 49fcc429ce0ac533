#include "drivers/aravis/scancontrol.h"

#include <cmath>

#include "arv_link.h"
#include "drivers/aravis/scancontrol_profile.h"

namespace cell {

struct ScanControlScanner::Impl {
  Impl(const ScannerConfig& c, bool prog)
      : cfg(c), program(prog), link({c.address, "", false, c.buffers, 0, 200, 5000}), clock(static_cast<int64_t>(scancontrol::kTimePeriodS * 1e9)) {
    scancontrol::parseMode(c.profile_mode.c_str(), mode);
    scaling = {c.scale_mm, c.offset_mm};
  }
  ScannerConfig cfg;
  bool program;
  arv::Link link;
  scancontrol::ClockMapper clock;
  scancontrol::Mode mode = scancontrol::Mode::Quarter;
  scancontrol::Scaling scaling;
  scancontrol::CounterTracker tracker;
  ScannerCounters counters;
  std::string error;
  bool open = false, started = false;
  // The frame being delivered (container mode: several profiles), kept out of the pool.
  ArvBuffer* current = nullptr;
  int row = 0, rows = 0;
  int64_t host_rx = 0;

  DriverStatus writeReg(uint32_t addr, uint32_t value, const char* what) {
    GError* e = nullptr;
    arv_device_write_register(link.device(), addr, value, &e);
    if (arv::Link::take(e, error, what)) return DriverStatus::DeviceError;
    return DriverStatus::Ok;
  }
  DriverStatus programDevice() {
    if (!program) return DriverStatus::Ok;
    uint32_t shutter = 0, idle = 0;
    const double period_us = 1e6 / cfg.rate_hz;
    const double idle_us = cfg.idle_us > 0 ? cfg.idle_us : period_us - cfg.exposure_us;
    if (!scancontrol::encodeExposureRegister(cfg.exposure_us, shutter))
      return fail(DriverStatus::InvalidArgument, "scanner.exposure_us outside 1..40950");
    if (!scancontrol::encodeExposureRegister(std::max(1.0, idle_us), idle))
      return fail(DriverStatus::InvalidArgument, "scanner.rate_hz and exposure_us give an idle time outside 1..40950 us");
    DriverStatus s = writeReg(kRegShutterTime, shutter, "shutter time register");
    if (s == DriverStatus::Ok) s = writeReg(kRegIdleTime, idle, "idle time register");
    // Internal trigger: 0; external: edge-trigger enable, bit 25 as we read the sensor manual
    // (not yet confirmed on a sensor: check with a scope before relying on it).
    if (s == DriverStatus::Ok) s = writeReg(kRegTrigger, cfg.trigger == "external" ? (1u << 25) : 0u, "trigger register");
    return s;
  }
  DriverStatus fail(DriverStatus s, std::string m) {
    error = std::move(m);
    return s;
  }
  void release() {
    if (current) link.push(current);
    current = nullptr;
    row = rows = 0;
  }
};

ScanControlScanner::ScanControlScanner(const ScannerConfig& cfg, bool program_registers)
    : d_(std::make_unique<Impl>(cfg, program_registers)) {}
ScanControlScanner::~ScanControlScanner() { close(); }

DriverStatus ScanControlScanner::open() {
  scancontrol::Mode m;
  if (!scancontrol::parseMode(d_->cfg.profile_mode.c_str(), m)) return d_->fail(DriverStatus::InvalidArgument, "unknown profile_mode");
  if (!d_->link.connect(d_->error)) {
    d_->link.markLost();
    return DriverStatus::Disconnected;
  }
  const DriverStatus s = d_->programDevice();
  d_->open = s == DriverStatus::Ok;
  return s;
}

DriverStatus ScanControlScanner::start() {
  Impl& d = *d_;
  if (!d.open) return DriverStatus::NotOpen;
  if (d.link.lost() || !d.link.connected()) {
    if (!d.link.reconnectDue()) return DriverStatus::Disconnected;
    if (!d.link.connect(d.error) || d.programDevice() != DriverStatus::Ok) {
      d.link.markLost();
      return DriverStatus::Disconnected;
    }
    d.started = false;
  }
  if (d.started) return DriverStatus::Ok;
  if (!d.link.startStream(d.error)) return DriverStatus::DeviceError;
  d.tracker = {};
  d.clock.reset();
  d.started = true;
  return DriverStatus::Ok;
}

DriverStatus ScanControlScanner::grab(Profile& out, int timeout_ms) {
  Impl& d = *d_;
  if (!d.open) return DriverStatus::NotOpen;
  if (!d.started) return DriverStatus::NotStarted;
  if (d.link.lost()) {
    d.release();
    d.link.stopStream();
    d.started = false;
    d.link.markLost();
    d.error = "control of the scanner lost";
    return DriverStatus::Disconnected;
  }
  const int bpp = scancontrol::bytesPerPoint(d.mode);
  const int points = d.cfg.points_per_profile;
  const std::size_t profile_bytes = static_cast<std::size_t>(points) * static_cast<std::size_t>(bpp);
  while (true) {
    if (!d.current) {
      ArvBuffer* b = d.link.pop(timeout_ms);
      if (!b) {
        ++d.counters.timeouts;
        if (!d.link.lost()) return DriverStatus::Timeout;
        d.link.stopStream();
        d.started = false;
        d.link.markLost();
        d.error = "control of the scanner lost (it stopped answering the heartbeat)";
        return DriverStatus::Disconnected;
      }
      size_t size = 0;
      arv_buffer_get_data(b, &size);
      if (arv_buffer_get_status(b) != ARV_BUFFER_STATUS_SUCCESS || size < profile_bytes || size % profile_bytes != 0) {
        ++d.counters.corrupt;
        d.link.push(b);
        d.error = "frame of " + std::to_string(size) + " bytes does not hold profiles of " + std::to_string(points) +
                  " points in " + d.cfg.profile_mode + " mode";
        return DriverStatus::Corrupt;
      }
      d.current = b;
      d.row = 0;
      d.rows = static_cast<int>(size / profile_bytes);
      if (d.mode != scancontrol::Mode::Container) d.rows = 1;
      d.host_rx = arv::hostNowNs();
    }
    size_t size = 0;
    const auto* data = static_cast<const uint8_t*>(arv_buffer_get_data(d.current, &size));
    const uint8_t* p = data + static_cast<std::size_t>(d.row) * profile_bytes;
    scancontrol::Stamp st;
    const DriverStatus s = scancontrol::decodeProfile(p, profile_bytes, d.mode, points, d.scaling, out, st);
    const int rows_left = d.rows - ++d.row;
    if (rows_left <= 0) d.release();
    if (s != DriverStatus::Ok) {
      ++d.counters.corrupt;
      return s;
    }
    if (!d.tracker.next(st.counter)) {
      d.counters.duplicates = d.tracker.duplicates;
      continue;  // the same profile again: drop it, deliver the next
    }
    d.counters.lost = d.tracker.lost;
    // Middle of the exposure on the sensor clock, mapped to ours. Later rows of a container
    // arrived with the frame: their host time is the frame's, the offset filter takes the min.
    double open_s = st.shutter_open_s, close_s = st.shutter_close_s;
    if (close_s < open_s) close_s += scancontrol::kTimePeriodS;
    const auto mid_ns = static_cast<int64_t>(std::fmod(0.5 * (open_s + close_s), scancontrol::kTimePeriodS) * 1e9);
    out.stamp_ns = d.clock.map(mid_ns, d.host_rx);
    ++d.counters.profiles;
    return DriverStatus::Ok;
  }
}

DriverStatus ScanControlScanner::stop() {
  if (!d_->open) return DriverStatus::NotOpen;
  d_->release();
  d_->link.stopStream();
  d_->started = false;
  return DriverStatus::Ok;
}

void ScanControlScanner::close() {
  if (!d_) return;
  d_->release();
  d_->link.disconnect();
  d_->open = d_->started = false;
}

ScannerCounters ScanControlScanner::counters() const { return d_->counters; }
std::string ScanControlScanner::lastError() const { return d_->error; }

}  // namespace cell

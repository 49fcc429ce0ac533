#pragma once
// Mock drivers: the Camera and LineScanner interfaces served by the simulated cell, with
// fault injection (timeouts, lost and duplicated profiles, disconnect/reconnect, corrupt
// frames, clock jitter). Built from the same interfaces as the real drivers; their own target.
#include <atomic>
#include <cstdint>

#include "common/clock.h"
#include "common/rng.h"
#include "drivers/camera.h"
#include "drivers/line_scanner.h"
#include "drivers/sim/sim_cell.h"

namespace cell {

/// Profiles at the configured rate; profile k is stamped start + k / rate and rendered from
/// the flange pose at that stamp, so a robot sweep builds a real scan.
class MockScanner final : public LineScanner {
 public:
  MockScanner(sim::SimCell& cell, const ScannerConfig& cfg, sim::FlangePoseFn flange,
              const Clock& clock, uint64_t seed);
  DriverStatus open() override;
  DriverStatus start() override;
  DriverStatus grab(Profile& out, int timeout_ms) override;
  DriverStatus stop() override;
  void close() override { open_ = false; started_ = false; }
  ScannerCounters counters() const override { return counters_; }
  void setFaults(const SensorFaults& f) { faults_ = f; }
  /// The sensor's counter is free-running; set where it stands (tests of the 24-bit wrap).
  void setCounter(uint32_t next) { counter_offset_ = next - static_cast<uint32_t>(next_index_); }

 private:
  sim::SimCell& cell_;
  ScannerConfig cfg_;
  sim::FlangePoseFn flange_;
  const Clock& clock_;
  Rng rng_;
  SensorFaults faults_;
  ScannerCounters counters_;
  bool open_ = false;
  bool started_ = false;
  int64_t start_ns_ = 0;
  int64_t disconnected_at_ns_ = -1;
  uint64_t next_index_ = 0;
  uint32_t counter_offset_ = 0;
  uint64_t delivered_ = 0;
  Profile last_;
};

/// Frames on grab() (software trigger), rendered from the flange pose at the grab time.
class MockCamera final : public Camera {
 public:
  MockCamera(sim::SimCell& cell, const CameraConfig& cfg, sim::FlangePoseFn flange,
             const Clock& clock, uint64_t seed);
  DriverStatus open() override;
  DriverStatus start() override;
  DriverStatus grab(Image& out, int timeout_ms) override;
  DriverStatus stop() override;
  void close() override { open_ = false; started_ = false; }
  DriverStatus setExposureUs(double us) override;
  DriverStatus setGainDb(double db) override;
  DriverStatus setTrigger(TriggerMode mode) override;
  CameraCounters counters() const override { return counters_; }
  void setFaults(const SensorFaults& f) { faults_ = f; }

 private:
  sim::SimCell& cell_;
  CameraConfig cfg_;
  sim::FlangePoseFn flange_;
  const Clock& clock_;
  Rng rng_;
  SensorFaults faults_;
  CameraCounters counters_;
  bool open_ = false;
  bool started_ = false;
  int64_t disconnected_at_ns_ = -1;
  uint64_t delivered_ = 0;
  uint16_t frame_id_ = 0;
  TriggerMode trigger_ = TriggerMode::Software;
  Image last_;
};

}  // namespace cell

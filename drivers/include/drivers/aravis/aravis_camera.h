#pragma once
// GigE Vision camera through Aravis (the Basler 2448x2048 of the cell, or any GenICam camera).
//
// Opened by numeric IP (a unicast to that address only); by serial only when the config
// allows discovery. start() creates one stream with a pre-allocated buffer pool; grab() pops a
// buffer, converts Mono8 or Bayer8 to grey into the caller's Image and gives the buffer back.
// Device timestamps are mapped onto the monotonic clock; the 16-bit frame id is followed
// through its wrap to count dropped frames. When the device reports control lost (or stops
// answering), grab() returns Disconnected and the next start()/grab() reconnects with a
// doubling back-off. No Aravis or GLib type appears here.
#include <memory>
#include <string>

#include "drivers/camera.h"
#include "drivers/config.h"

namespace cell {

class AravisCamera : public Camera {
 public:
  explicit AravisCamera(const CameraConfig& cfg);
  ~AravisCamera() override;
  AravisCamera(const AravisCamera&) = delete;
  AravisCamera& operator=(const AravisCamera&) = delete;

  DriverStatus open() override;
  DriverStatus start() override;
  DriverStatus grab(Image& out, int timeout_ms) override;
  DriverStatus stop() override;
  void close() override;
  DriverStatus setExposureUs(double us) override;
  DriverStatus setGainDb(double db) override;
  DriverStatus setTrigger(TriggerMode mode) override;
  CameraCounters counters() const override;

  /// The last error in words (device refusals, connection problems).
  std::string lastError() const override;
  std::string pixelFormat() const;
  int width() const;
  int height() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> d_;
};

}  // namespace cell

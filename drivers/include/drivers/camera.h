#pragma once
// Camera driver interface.
//
// Lifecycle: open() -> start() -> grab()* -> stop() -> close(). open() connects and applies the
// settings; start() begins acquisition into the driver's pre-allocated buffers; grab() copies
// the next frame into the caller's Image. Calls out of order return NotOpen / NotStarted.
// Every call returns a status, never throws after open(). Thread: one owner thread.
#include <cstdint>
#include <string>

#include "drivers/types.h"

namespace cell {

enum class DriverStatus {
  Ok,
  Timeout,          ///< nothing arrived within the timeout; the device may still be alive
  NotOpen,
  NotStarted,
  Disconnected,     ///< the device is gone; the driver tries to reconnect on the next start()
  Corrupt,          ///< a frame/profile arrived but failed its integrity checks; it was dropped
  InvalidArgument,  ///< a setting outside the device's range
  DeviceError,      ///< the device refused a command
};

const char* toString(DriverStatus s);

enum class TriggerMode { Software, Hardware, FreeRun };

struct CameraCounters {
  uint64_t frames = 0;
  uint64_t timeouts = 0;
  uint64_t dropped = 0;   ///< frames lost (frame id gaps, incomplete buffers)
  uint64_t corrupt = 0;
  uint64_t reconnects = 0;
};

class Camera {
 public:
  virtual ~Camera() = default;
  virtual DriverStatus open() = 0;
  virtual DriverStatus start() = 0;
  /// Wait up to timeout_ms for the next frame (with a software trigger, trigger one first).
  virtual DriverStatus grab(Image& out, int timeout_ms) = 0;
  virtual DriverStatus stop() = 0;
  virtual void close() = 0;
  virtual DriverStatus setExposureUs(double us) = 0;
  virtual DriverStatus setGainDb(double db) = 0;
  virtual DriverStatus setTrigger(TriggerMode mode) = 0;
  virtual CameraCounters counters() const = 0;
  /// The last error in words (empty when the driver has nothing to add to its status).
  virtual std::string lastError() const { return {}; }
};

}  // namespace cell

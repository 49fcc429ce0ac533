#pragma once
// Laser line scanner driver interface.
//
// Lifecycle: open() -> start() -> grab()* -> stop() -> close(), as for Camera. Profiles arrive
// at the sensor's rate; grab() returns the oldest profile not yet delivered (in order), copying
// it into the caller's buffer. Lost profiles show as gaps of the 24-bit counter and are
// counted. Every call returns a status, never throws after open(). Thread: one owner thread.
#include "drivers/camera.h"
#include <string>

#include "drivers/types.h"

namespace cell {

struct ScannerCounters {
  uint64_t profiles = 0;
  uint64_t lost = 0;        ///< counted from counter gaps
  uint64_t duplicates = 0;  ///< same counter delivered twice (dropped)
  uint64_t timeouts = 0;
  uint64_t corrupt = 0;
};

class LineScanner {
 public:
  virtual ~LineScanner() = default;
  virtual DriverStatus open() = 0;
  virtual DriverStatus start() = 0;
  virtual DriverStatus grab(Profile& out, int timeout_ms) = 0;
  virtual DriverStatus stop() = 0;
  virtual void close() = 0;
  virtual ScannerCounters counters() const = 0;
  /// The last error in words (empty when the driver has nothing to add to its status).
  virtual std::string lastError() const { return {}; }
};

}  // namespace cell

#pragma once
// scanCONTROL profile data: pure functions, no device and no Aravis.
//
// A profile arrives as one GigE Vision frame of (bytes per point) x (points) bytes; in
// container mode one frame carries many profiles, one row each. Point formats:
//   full     64 B/point: 4 reflections of 16 B (the first one is used)
//   quarter  16 B/point: 1 reflection of four big-endian 32-bit words
//            [2 bits 0 | width 10 | max intensity 10 | threshold 10] [X 16 | Z 16] [moment0] [moment1]
//   pure      4 B/point: [X 16 | Z 16] big-endian (also each row of a container)
// x_mm = (X - 32768) * scale, z_mm = (Z - 32768) * scale + offset; X or Z = 0: no reflection.
// The last 16 bytes of every profile are the timestamp block and overwrite the end of the
// data: word0 bits 23..0 the profile counter, word1 shutter open, word3 shutter close, in
// the sensor time format (7 bits s, 13 bits 1/8000 s cycles, 12 bits 1/(8000*3072) s).
#include <cstddef>
#include <cstdint>

#include "drivers/camera.h"
#include "drivers/types.h"

namespace cell::scancontrol {

enum class Mode { Full, Quarter, Pure, Container };
bool parseMode(const char* s, Mode& out);
int bytesPerPoint(Mode m);

struct Scaling {
  double scale_mm = 0.002;
  double offset_mm = 95.0;
};

struct Stamp {
  uint32_t counter = 0;
  double shutter_open_s = 0;   ///< within the sensor's 128 s period
  double shutter_close_s = 0;
  uint32_t word2 = 0;          ///< encoder count or digital inputs
};

constexpr double kTimePeriodS = 128.0;
double decodeTime(uint32_t w);
uint32_t encodeTime(double s);  ///< s modulo 128

/// Exposure / idle register value: bits 0-11 = us / 10, bits 12-15 = us mod 10; 1..40950 us.
bool encodeExposureRegister(double us, uint32_t& reg);
double decodeExposureRegister(uint32_t reg);

/// Decode one profile of `points` points (len must be points * bytesPerPoint(mode); Container
/// uses the Pure layout per row). `out` is resized to `points`; points overwritten by the
/// timestamp block and points without reflection are invalid (NaN).
DriverStatus decodeProfile(const uint8_t* data, std::size_t len, Mode mode, int points, const Scaling& scaling,
                           Profile& out, Stamp& stamp);

/// Test and fake-device side: encode points (x_mm, z_mm; NaN = none) and a stamp into the
/// wire layout of `mode`. `buf` must hold points * bytesPerPoint(mode) bytes.
void encodeProfile(const float* x_mm, const float* z_mm, const uint16_t* intensity, int points, Mode mode,
                   const Scaling& scaling, const Stamp& stamp, uint8_t* buf);

/// Maps a sensor or device clock onto the host monotonic clock. Each sample pairs a device
/// time with the host time it was received; the offset is the smallest (host - device) seen
/// over the last `window` samples (reception only ever adds latency). A wrapping device clock
/// (`period_ns` > 0) is unwrapped first.
class ClockMapper {
 public:
  explicit ClockMapper(int64_t period_ns = 0, int window = 256) : period_(period_ns), window_(window) {}
  /// Add a sample; returns the device time mapped to host time.
  int64_t map(int64_t device_ns, int64_t host_ns);
  int64_t unwrapped(int64_t device_ns);
  void reset() { started_ = false; }

 private:
  int64_t period_;
  int window_;
  bool started_ = false;
  int64_t last_raw_ = 0, turns_ = 0;
  int64_t offset_ = 0, next_offset_ = 0;
  int count_ = 0;
};

/// Counts lost and duplicate profiles from consecutive 24-bit counters.
struct CounterTracker {
  bool have = false;
  uint32_t last = 0;
  uint64_t lost = 0, duplicates = 0;
  /// false for a duplicate (drop it).
  bool next(uint32_t counter);
};

}  // namespace cell::scancontrol

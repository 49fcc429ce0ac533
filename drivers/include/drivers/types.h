#pragma once
// Sensor data as the drivers deliver it. Buffers are owned by the caller and reused: a grab()
// resizes them on the first call and then only overwrites (no allocation in steady state).
#include <cstdint>
#include <vector>

namespace cell {

/// One laser line profile in the laser frame L (x along the line, z along the beam), metres.
struct Profile {
  int64_t stamp_ns = 0;  ///< monotonic clock, middle of the exposure
  uint32_t counter = 0;  ///< the sensor's 24-bit profile counter (wraps at 2^24)
  std::vector<float> x_m;
  std::vector<float> z_m;
  std::vector<uint16_t> intensity;
  std::vector<uint8_t> valid;  ///< 1 where the point is a measurement; x, z are NaN otherwise

  void resize(std::size_t n) {
    x_m.resize(n);
    z_m.resize(n);
    intensity.resize(n);
    valid.resize(n);
  }
  std::size_t size() const { return x_m.size(); }
};

constexpr uint32_t kProfileCounterMask = (1u << 24) - 1;

/// Profiles lost between two counters of a 24-bit wrapping counter (0 for consecutive).
inline uint32_t profilesLost(uint32_t previous, uint32_t current) {
  return ((current - previous) & kProfileCounterMask) - 1u;
}

/// An 8-bit grey image, row-major, stride = width.
struct Image {
  int width = 0;
  int height = 0;
  int64_t stamp_ns = 0;    ///< monotonic clock, middle of the exposure
  uint16_t frame_id = 0;   ///< GigE Vision block id: 16 bit, wraps, 0 is never used
  std::vector<uint8_t> data;

  void resize(int w, int h) {
    width = w;
    height = h;
    data.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  }
  uint8_t at(int u, int v) const { return data[static_cast<std::size_t>(v) * width + u]; }
};

/// Next GigE Vision frame id after `id`: 1..65535, skipping 0.
inline uint16_t nextFrameId(uint16_t id) { return id == 0xFFFF ? 1 : static_cast<uint16_t>(id + 1); }

}  // namespace cell

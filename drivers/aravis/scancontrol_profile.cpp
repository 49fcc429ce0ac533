#include "drivers/aravis/scancontrol_profile.h"

#include <cmath>
#include <cstring>
#include <limits>

namespace cell::scancontrol {
namespace {

uint32_t be32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}
void putBe32(uint8_t* p, uint32_t v) {
  p[0] = static_cast<uint8_t>(v >> 24);
  p[1] = static_cast<uint8_t>(v >> 16);
  p[2] = static_cast<uint8_t>(v >> 8);
  p[3] = static_cast<uint8_t>(v);
}
uint16_t rawOf(double mm, double offset, double scale) {
  const double r = std::round((mm - offset) / scale) + 32768.0;
  return static_cast<uint16_t>(std::min(65535.0, std::max(1.0, r)));
}

}  // namespace

bool parseMode(const char* s, Mode& out) {
  if (!std::strcmp(s, "full")) out = Mode::Full;
  else if (!std::strcmp(s, "quarter")) out = Mode::Quarter;
  else if (!std::strcmp(s, "pure")) out = Mode::Pure;
  else if (!std::strcmp(s, "container")) out = Mode::Container;
  else return false;
  return true;
}

int bytesPerPoint(Mode m) {
  switch (m) {
    case Mode::Full: return 64;
    case Mode::Quarter: return 16;
    case Mode::Pure:
    case Mode::Container: return 4;
  }
  return 4;
}

double decodeTime(uint32_t w) {
  const uint32_t sec = w >> 25;
  const uint32_t cycles = (w >> 12) & 0x1FFF;
  const uint32_t offset = w & 0xFFF;
  return sec + cycles / 8000.0 + offset / (8000.0 * 3072.0);
}

uint32_t encodeTime(double s) {
  s = std::fmod(s, kTimePeriodS);
  if (s < 0) s += kTimePeriodS;
  const auto ticks = static_cast<uint64_t>(std::llround(s * 8000.0 * 3072.0));
  const uint64_t sec = ticks / (8000ull * 3072ull);
  const uint64_t rem = ticks % (8000ull * 3072ull);
  return static_cast<uint32_t>(((sec & 0x7F) << 25) | ((rem / 3072) << 12) | (rem % 3072));
}

bool encodeExposureRegister(double us, uint32_t& reg) {
  if (!std::isfinite(us) || us < 1.0 || us > 40950.0) return false;
  const auto v = static_cast<uint32_t>(std::llround(us));
  reg = ((v % 10) << 12) | (v / 10);
  return true;
}

double decodeExposureRegister(uint32_t reg) { return (reg & 0xFFF) * 10.0 + ((reg >> 12) & 0xF); }

DriverStatus decodeProfile(const uint8_t* data, std::size_t len, Mode mode, int points, const Scaling& sc,
                           Profile& out, Stamp& stamp) {
  const int bpp = bytesPerPoint(mode);
  if (points < 5 || !data || len != static_cast<std::size_t>(points) * static_cast<std::size_t>(bpp)) return DriverStatus::Corrupt;
  const uint8_t* ts = data + len - 16;
  stamp.counter = be32(ts) & kProfileCounterMask;
  stamp.shutter_open_s = decodeTime(be32(ts + 4));
  stamp.word2 = be32(ts + 8);
  stamp.shutter_close_s = decodeTime(be32(ts + 12));
  out.resize(static_cast<std::size_t>(points));
  out.counter = stamp.counter;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::size_t data_end = len - 16;  // bytes from here on are the timestamp
  for (int i = 0; i < points; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const std::size_t at = k * static_cast<std::size_t>(bpp);
    uint32_t xz = 0, info = 0;
    bool present = true;
    if (mode == Mode::Pure || mode == Mode::Container) {
      present = at + 4 <= data_end;
      if (present) xz = be32(data + at);
    } else {  // the first reflection of the point
      present = at + 16 <= data_end;
      if (present) {
        info = be32(data + at);
        xz = be32(data + at + 4);
      }
    }
    const uint32_t rx = xz >> 16, rz = xz & 0xFFFF;
    if (!present || rx == 0 || rz == 0) {
      out.x_m[k] = out.z_m[k] = nan;
      out.intensity[k] = 0;
      out.valid[k] = 0;
      continue;
    }
    out.x_m[k] = static_cast<float>((static_cast<double>(rx) - 32768.0) * sc.scale_mm * 1e-3);
    out.z_m[k] = static_cast<float>(((static_cast<double>(rz) - 32768.0) * sc.scale_mm + sc.offset_mm) * 1e-3);
    out.intensity[k] = static_cast<uint16_t>((info >> 10) & 0x3FF);
    out.valid[k] = 1;
  }
  return DriverStatus::Ok;
}

void encodeProfile(const float* x_mm, const float* z_mm, const uint16_t* intensity, int points, Mode mode,
                   const Scaling& sc, const Stamp& stamp, uint8_t* buf) {
  const int bpp = bytesPerPoint(mode);
  std::memset(buf, 0, static_cast<std::size_t>(points) * static_cast<std::size_t>(bpp));
  for (int i = 0; i < points; ++i) {
    uint8_t* p = buf + static_cast<std::size_t>(i) * static_cast<std::size_t>(bpp);
    uint32_t xz = 0;
    if (std::isfinite(x_mm[i]) && std::isfinite(z_mm[i]))
      xz = (uint32_t{rawOf(x_mm[i], 0.0, sc.scale_mm)} << 16) | rawOf(z_mm[i], sc.offset_mm, sc.scale_mm);
    if (mode == Mode::Pure || mode == Mode::Container) {
      putBe32(p, xz);
    } else {
      const uint32_t inten = intensity ? std::min<uint32_t>(intensity[i], 0x3FF) : 0;
      for (int r = 0; r < (mode == Mode::Full ? 4 : 1); ++r) {  // full: the same return 4 times
        putBe32(p + 16 * r, (3u << 20) | (inten << 10) | 40u);
        putBe32(p + 16 * r + 4, xz);
        putBe32(p + 16 * r + 8, inten * 5);
        putBe32(p + 16 * r + 12, inten * 7);
      }
    }
  }
  uint8_t* ts = buf + static_cast<std::size_t>(points) * static_cast<std::size_t>(bpp) - 16;
  putBe32(ts, stamp.counter & kProfileCounterMask);
  putBe32(ts + 4, encodeTime(stamp.shutter_open_s));
  putBe32(ts + 8, stamp.word2);
  putBe32(ts + 12, encodeTime(stamp.shutter_close_s));
}

int64_t ClockMapper::unwrapped(int64_t device_ns) {
  if (period_ <= 0) return device_ns;
  if (started_ && device_ns < last_raw_ - period_ / 2) ++turns_;
  last_raw_ = device_ns;
  return device_ns + turns_ * period_;
}

int64_t ClockMapper::map(int64_t device_ns, int64_t host_ns) {
  const int64_t d = unwrapped(device_ns);
  const int64_t off = host_ns - d;
  if (!started_) {
    started_ = true;
    offset_ = next_offset_ = off;
    count_ = 0;
  }
  // Two overlapping minima: the current one and the one being collected for the next
  // window, so that a drifting clock is followed within two windows.
  if (off < offset_) offset_ = off;
  if (count_ == 0 || off < next_offset_) next_offset_ = off;
  if (++count_ >= window_) {
    offset_ = next_offset_;
    count_ = 0;
  }
  return d + offset_;
}

bool CounterTracker::next(uint32_t counter) {
  counter &= kProfileCounterMask;
  if (have && counter == last) {
    ++duplicates;
    return false;
  }
  if (have) lost += profilesLost(last, counter);
  have = true;
  last = counter;
  return true;
}

}  // namespace cell::scancontrol

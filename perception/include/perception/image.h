#pragma once
// A read-only view of an 8-bit grey image (row-major, stride = width), and a mask buffer.
#include <cstdint>
#include <vector>

namespace cell::perception {

struct ImageView {
  int width = 0;
  int height = 0;
  const uint8_t* data = nullptr;
  bool empty() const { return data == nullptr || width <= 0 || height <= 0; }
};

struct Mask {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> data;  ///< 255 set, 0 clear
  bool at(int u, int v) const {
    return u >= 0 && v >= 0 && u < width && v < height && data[static_cast<std::size_t>(v) * width + u] != 0;
  }
  std::size_t count() const {
    std::size_t n = 0;
    for (uint8_t b : data) n += b ? 1 : 0;
    return n;
  }
};

}  // namespace cell::perception

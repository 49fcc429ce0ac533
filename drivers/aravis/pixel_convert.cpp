#include "drivers/aravis/pixel_convert.h"

#include <arv.h>

#include <cstdio>
#include <cstring>
#include <opencv2/imgproc.hpp>

namespace cell {
namespace {
struct Format {
  uint32_t code;
  const char* name;
  int bytes_per_pixel;
  int cv_code;  ///< -1: copy (Mono8), -2: high byte (Mono16)
};
// OpenCV names a Bayer pattern from the 2x2 block's second row: GenICam's RG is its BG.
const Format kFormats[] = {
    {ARV_PIXEL_FORMAT_MONO_8, "Mono8", 1, -1},
    {ARV_PIXEL_FORMAT_MONO_16, "Mono16", 2, -2},
    {ARV_PIXEL_FORMAT_RGB_8_PACKED, "RGB8", 3, cv::COLOR_RGB2GRAY},
    {ARV_PIXEL_FORMAT_BGR_8_PACKED, "BGR8", 3, cv::COLOR_BGR2GRAY},
    {ARV_PIXEL_FORMAT_BAYER_RG_8, "BayerRG8", 1, cv::COLOR_BayerBG2GRAY},
    {ARV_PIXEL_FORMAT_BAYER_GR_8, "BayerGR8", 1, cv::COLOR_BayerGB2GRAY},
    {ARV_PIXEL_FORMAT_BAYER_GB_8, "BayerGB8", 1, cv::COLOR_BayerGR2GRAY},
    {ARV_PIXEL_FORMAT_BAYER_BG_8, "BayerBG8", 1, cv::COLOR_BayerRG2GRAY},
};

const Format* find(uint32_t code) {
  for (const auto& f : kFormats)
    if (f.code == code) return &f;
  return nullptr;
}
}  // namespace

std::string pixelFormatName(uint32_t pfnc) {
  if (const Format* f = find(pfnc)) return f->name;
  // Names of some common formats we do not convert, for the message.
  switch (pfnc) {
    case ARV_PIXEL_FORMAT_MONO_10: return "Mono10";
    case ARV_PIXEL_FORMAT_MONO_12: return "Mono12";
    case ARV_PIXEL_FORMAT_MONO_12_PACKED: return "Mono12Packed";
    case ARV_PIXEL_FORMAT_YUV_422_PACKED: return "YUV422Packed";
    case ARV_PIXEL_FORMAT_RGBA_8_PACKED: return "RGBa8";
    default: break;
  }
  char b[16];
  std::snprintf(b, sizeof b, "0x%08x", pfnc);
  return b;
}

bool frameToGrey(uint32_t pfnc, const uint8_t* data, std::size_t size, int w, int h, Image& out, std::string& error) {
  const Format* f = find(pfnc);
  if (!f) {
    error = "pixel format " + pixelFormatName(pfnc) + " is not converted (Mono8, Mono16, RGB8, BGR8, Bayer*8 are)";
    return false;
  }
  const std::size_t pixels = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  if (w <= 0 || h <= 0 || !data || size < pixels * static_cast<std::size_t>(f->bytes_per_pixel)) {
    error = std::string("a ") + f->name + " frame of " + std::to_string(w) + " x " + std::to_string(h) + " needs " +
            std::to_string(pixels * static_cast<std::size_t>(f->bytes_per_pixel)) + " bytes, got " + std::to_string(size);
    return false;
  }
  if (out.width != w || out.height != h) out.resize(w, h);
  if (f->cv_code == -1) {
    std::memcpy(out.data.data(), data, pixels);
  } else if (f->cv_code == -2) {
    for (std::size_t i = 0; i < pixels; ++i) out.data[i] = data[2 * i + 1];  // little-endian: the high byte
  } else {
    const cv::Mat src(h, w, f->bytes_per_pixel == 3 ? CV_8UC3 : CV_8UC1, const_cast<uint8_t*>(data));
    cv::Mat dst(h, w, CV_8UC1, out.data.data());
    cv::cvtColor(src, dst, f->cv_code);
  }
  return true;
}

}  // namespace cell

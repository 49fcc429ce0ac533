#pragma once
// A camera frame in its GenICam pixel format (PFNC code) -> the grey image the cell uses.
// Mono8 is copied, Mono16 keeps its high byte, RGB8 / BGR8 and the four Bayer 8-bit mosaics
// are converted to luminance; any other format is refused with its name, never copied as
// something it is not.
#include <cstddef>
#include <cstdint>
#include <string>

#include "drivers/types.h"

namespace cell {

/// The name of a pixel format this converter knows ("Mono16", "BayerRG8"...), else "0x...".
std::string pixelFormatName(uint32_t pfnc);
/// Convert one frame of w x h pixels; false with `error` set when the format is not one we
/// convert or the buffer is shorter than the format needs.
bool frameToGrey(uint32_t pfnc, const uint8_t* data, std::size_t size, int w, int h, Image& out, std::string& error);

}  // namespace cell

// libFuzzer target for the RSI parser (and the writer fed with what it parsed).
#include <cstddef>
#include <cstdint>

#include "kuka_rsi/rsi_message.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cell::rsi::RobFrame f;
  const cell::rsi::RobSchema schema;
  const auto r = cell::rsi::parseRob(reinterpret_cast<const char*>(data), size, schema, f);
  if (r == cell::rsi::ParseResult::Ok || f.ipoc_len > 0) {
    char out[1024];
    cell::rsi::SenFrame sen;
    for (std::size_t i = 0; i < 6; ++i) sen.correction[i] = f.rist[i];
    cell::rsi::writeSen(cell::rsi::SenSchema{}, sen, f.ipoc.data(), f.ipoc_len, out, sizeof out);
  }
  return 0;
}

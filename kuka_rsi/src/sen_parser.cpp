// A strict reader of our own <Sen> answers: the proof, in tests and the fuzzer, that what the
// cycle sends is well formed. It accepts exactly writeSen()'s layout and nothing else.
#include <charconv>
#include <cmath>
#include <cstring>

#include "kuka_rsi/rsi_message.h"

namespace cell::rsi {
namespace {

struct Reader {
  const char* p;
  const char* end;
  bool failed = false;
  bool truncated = false;
  bool lit(const char* s) {
    const std::size_t n = std::strlen(s);
    if (failed) return false;
    if (static_cast<std::size_t>(end - p) < n) {
      truncated = std::memcmp(p, s, static_cast<std::size_t>(end - p)) == 0;
      failed = true;
      return false;
    }
    if (std::memcmp(p, s, n) != 0) return failed = true, false;
    p += n;
    return true;
  }
  bool number(double& v) {
    if (failed) return false;
    const char* q = p;
    while (q < end && *q != '"') ++q;
    if (q == end) return failed = truncated = true, false;
    const auto r = std::from_chars(p, q, v);
    if (r.ec != std::errc() || r.ptr != q || !std::isfinite(v)) return failed = true, false;
    p = q;
    return true;
  }
  bool bit(bool& b) {
    if (failed) return false;
    if (p >= end) return failed = truncated = true, false;
    if (*p != '0' && *p != '1') return failed = true, false;
    b = *p++ == '1';
    return true;
  }
};

}  // namespace

ParseResult parseSen(const char* data, std::size_t len, const SenSchema& schema, SenFrame& out,
                     std::array<char, 24>& ipoc, uint8_t& ipoc_len) {
  out = SenFrame{};
  ipoc_len = 0;
  ipoc[0] = 0;
  if (data == nullptr || len == 0) return ParseResult::Empty;
  Reader r{data, data + len};
  static const char* const kCart[6] = {" X=\"", "\" Y=\"", "\" Z=\"", "\" A=\"", "\" B=\"", "\" C=\""};
  static const char* const kAxis[6] = {" A1=\"", "\" A2=\"", "\" A3=\"", "\" A4=\"", "\" A5=\"", "\" A6=\""};
  r.lit("<Sen Type=\"");
  r.lit(schema.sentype.data());
  r.lit("\"><");
  r.lit(schema.correction_tag.data());
  for (std::size_t i = 0; i < 6; ++i) {
    r.lit(schema.axis ? kAxis[i] : kCart[i]);
    r.number(out.correction[i]);
  }
  r.lit("\"/>");
  auto flag = [&](const std::array<char, kMaxTag>& tag, bool& v) {
    r.lit("<");
    r.lit(tag.data());
    r.lit(">");
    r.bit(v);
    r.lit("</");
    r.lit(tag.data());
    r.lit(">");
  };
  if (schema.digout_tag[0]) flag(schema.digout_tag, out.digout);
  if (schema.send_stop && schema.stop_tag[0]) flag(schema.stop_tag, out.stop);
  r.lit("<IPOC>");
  if (!r.failed) {
    const char* b = r.p;
    while (r.p < r.end && *r.p >= '0' && *r.p <= '9') ++r.p;
    const std::size_t n = static_cast<std::size_t>(r.p - b);
    if (n == 0 || n > 20) return r.p == r.end ? ParseResult::Truncated : ParseResult::BadIpoc;
    std::memcpy(ipoc.data(), b, n);
    ipoc[n] = 0;
    ipoc_len = static_cast<uint8_t>(n);
  }
  r.lit("</IPOC></Sen>");
  if (r.failed) return r.truncated ? ParseResult::Truncated : ParseResult::Malformed;
  if (r.p != r.end) return ParseResult::TrailingData;
  return ParseResult::Ok;
}

}  // namespace cell::rsi

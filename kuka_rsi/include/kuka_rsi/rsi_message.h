#pragma once
// RSI XML messages. Real-time safe: parsing and formatting use only the caller's fixed
// buffers, never allocate, never throw; malformed input returns a reason code.
//
// Parsing is by element name, not by position: attribute order, whitespace between elements,
// Type or TYPE, a nested <Dat TaskType="b"> (KR C2), extra unknown elements and numbers with
// any count of decimals are accepted. IPOC is kept verbatim (an opaque token).
#include <array>
#include <cstddef>
#include <cstdint>

namespace cell::rsi {

enum class ParseResult : uint8_t {
  Ok,
  Empty,
  TooLong,
  NotXml,         ///< does not start with an element
  WrongRoot,      ///< the root element is not <Rob>
  Truncated,      ///< ends before </Rob>
  Malformed,      ///< broken tag or attribute syntax, mismatched end tag
  TooDeep,        ///< nesting deeper than we accept
  BadNumber,      ///< an attribute of a known element is not a number
  NoIpoc,
  BadIpoc,        ///< IPOC empty, not digits, or longer than 20 digits
  TrailingData,   ///< something other than whitespace after </Rob>
};
const char* toString(ParseResult r);
constexpr int kParseResultCount = 12;

constexpr std::size_t kMaxPacket = 4096;
constexpr std::size_t kMaxTag = 24;

/// Tags read from the robot besides the fixed ones, set before start.
struct RobSchema {
  std::array<char, kMaxTag> digin_tag{'D', 'i', 'L', 0};
};

struct RobFrame {
  bool has_rist = false, has_rsol = false, has_aipos = false, has_aspos = false;
  bool has_delay = false, has_digin = false;
  std::array<double, 6> rist{};   ///< X Y Z [mm] A B C [deg]
  std::array<double, 6> rsol{};
  std::array<double, 6> aipos{};  ///< A1..A6 [deg]
  std::array<double, 6> aspos{};
  int64_t delay = 0;              ///< consecutive late answers seen by the robot
  uint64_t digin = 0;
  std::array<char, 24> ipoc{};    ///< verbatim digits, NUL-terminated
  uint8_t ipoc_len = 0;
  uint16_t unknown_elements = 0;
};

/// Parse one datagram. `out` is fully overwritten.
ParseResult parseRob(const char* data, std::size_t len, const RobSchema& schema, RobFrame& out);

/// What the PC sends back.
struct SenSchema {
  std::array<char, kMaxTag> sentype{'I', 'm', 'F', 'r', 'e', 'e', 0};
  std::array<char, kMaxTag> correction_tag{'R', 'K', 'o', 'r', 'r', 0};
  bool axis = false;  ///< correction attributes A1..A6 instead of X Y Z A B C
  bool send_stop = true;
  std::array<char, kMaxTag> stop_tag{'S', 't', 'o', 'p', 0};
  std::array<char, kMaxTag> digout_tag{'D', 'i', 'O', 0};  ///< empty: not sent
};

struct SenFrame {
  std::array<double, 6> correction{};
  bool digout = false;
  bool stop = false;
};

/// Format the answer echoing `ipoc` into `buf`; returns its length, 0 if it does not fit.
std::size_t writeSen(const SenSchema& schema, const SenFrame& sen, const char* ipoc, std::size_t ipoc_len,
                     char* buf, std::size_t cap);

/// Read back an answer exactly as writeSen() formats it for `schema` (tests, the fuzzer, the
/// simulated robot): every number finite, the IPOC digits copied to `ipoc` (NUL-terminated).
/// Strict: any other byte sequence is Malformed (or Truncated when it stops early).
ParseResult parseSen(const char* data, std::size_t len, const SenSchema& schema, SenFrame& out,
                     std::array<char, 24>& ipoc, uint8_t& ipoc_len);

/// Copy a tag name into a schema field; false if too long or not a valid XML name.
bool setTag(std::array<char, kMaxTag>& dst, const char* name);

}  // namespace cell::rsi

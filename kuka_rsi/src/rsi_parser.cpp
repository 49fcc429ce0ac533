#include <charconv>
#include <cstring>

#include "kuka_rsi/rsi_message.h"

namespace cell::rsi {

const char* toString(ParseResult r) {
  switch (r) {
    case ParseResult::Ok: return "ok";
    case ParseResult::Empty: return "empty";
    case ParseResult::TooLong: return "too_long";
    case ParseResult::NotXml: return "not_xml";
    case ParseResult::WrongRoot: return "wrong_root";
    case ParseResult::Truncated: return "truncated";
    case ParseResult::Malformed: return "malformed";
    case ParseResult::TooDeep: return "too_deep";
    case ParseResult::BadNumber: return "bad_number";
    case ParseResult::NoIpoc: return "no_ipoc";
    case ParseResult::BadIpoc: return "bad_ipoc";
    case ParseResult::TrailingData: return "trailing_data";
  }
  return "?";
}

bool setTag(std::array<char, kMaxTag>& dst, const char* name) {
  const std::size_t n = std::strlen(name);
  if (n >= kMaxTag) return false;
  for (std::size_t i = 0; i < n; ++i) {
    const char c = name[i];
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || c == '_' || (i > 0 && ((c >= '0' && c <= '9') || c == '-' || c == '.'));
    if (!ok) return false;
  }
  std::memcpy(dst.data(), name, n);
  dst[n] = 0;
  return true;
}

namespace {

// A bounds-checked cursor: every read checks the end first.
struct Cursor {
  const char* p;
  const char* end;
  bool atEnd() const { return p >= end; }
  char peek() const { return p < end ? *p : '\0'; }
  void skipSpace() {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) ++p;
  }
};

bool isNameChar(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-' ||
         c == '.' || c == ':';
}

struct Span {
  const char* p = nullptr;
  std::size_t n = 0;
  bool is(const char* s) const {
    const std::size_t k = std::strlen(s);
    return k == n && std::memcmp(p, s, n) == 0;
  }
  bool is(const std::array<char, kMaxTag>& s) const { return s[0] != 0 && is(s.data()); }
};

bool readName(Cursor& c, Span& out) {
  const char* b = c.p;
  while (c.p < c.end && isNameChar(*c.p)) ++c.p;
  out = {b, static_cast<std::size_t>(c.p - b)};
  return out.n > 0;
}

bool parseNumber(const Span& s, double& v) {
  const char* b = s.p;
  const char* e = s.p + s.n;
  while (b < e && *b == ' ') ++b;
  while (e > b && e[-1] == ' ') --e;
  if (b < e && *b == '+') ++b;
  if (b == e) return false;
  const auto r = std::from_chars(b, e, v);
  return r.ec == std::errc() && r.ptr == e;
}

bool parseInteger(const Span& s, int64_t& v) {
  const char* b = s.p;
  const char* e = s.p + s.n;
  while (b < e && (*b == ' ' || *b == '\n' || *b == '\r' || *b == '\t')) ++b;
  while (e > b && (e[-1] == ' ' || e[-1] == '\n' || e[-1] == '\r' || e[-1] == '\t')) --e;
  if (b == e) return false;
  const auto r = std::from_chars(b, e, v);
  return r.ec == std::errc() && r.ptr == e;
}

enum class Known { None, RIst, RSol, AIPos, ASPos, Delay, Ipoc, Digin, Dat };

Known classify(const Span& name, const RobSchema& schema) {
  if (name.is("RIst")) return Known::RIst;
  if (name.is("RSol")) return Known::RSol;
  if (name.is("AIPos")) return Known::AIPos;
  if (name.is("ASPos")) return Known::ASPos;
  if (name.is("Delay")) return Known::Delay;
  if (name.is("IPOC")) return Known::Ipoc;
  if (name.is("Dat")) return Known::Dat;
  if (name.is(schema.digin_tag)) return Known::Digin;
  return Known::None;
}

// Index of a pose attribute: X Y Z A B C -> 0..5; A1..A6 -> 0..5 for axis elements.
int poseIndex(const Span& a, bool axis) {
  if (axis) {
    if (a.n == 2 && a.p[0] == 'A' && a.p[1] >= '1' && a.p[1] <= '6') return a.p[1] - '1';
    return -1;
  }
  if (a.n != 1) return -1;
  switch (a.p[0]) {
    case 'X': return 0;
    case 'Y': return 1;
    case 'Z': return 2;
    case 'A': return 3;
    case 'B': return 4;
    case 'C': return 5;
    default: return -1;
  }
}

}  // namespace

ParseResult parseRob(const char* data, std::size_t len, const RobSchema& schema, RobFrame& out) {
  out = RobFrame{};
  if (data == nullptr || len == 0) return ParseResult::Empty;
  if (len > kMaxPacket) return ParseResult::TooLong;
  Cursor c{data, data + len};
  c.skipSpace();
  // An XML declaration is tolerated.
  if (c.end - c.p >= 5 && std::memcmp(c.p, "<?xml", 5) == 0) {
    while (!c.atEnd() && !(c.peek() == '?' && c.p + 1 < c.end && c.p[1] == '>')) ++c.p;
    if (c.atEnd()) return ParseResult::Truncated;
    c.p += 2;
    c.skipSpace();
  }
  if (c.peek() != '<') return c.atEnd() ? ParseResult::Empty : ParseResult::NotXml;
  constexpr int kMaxDepth = 8;
  Span stack[kMaxDepth];
  int depth = 0;
  bool root_closed = false;
  bool seen_root = false;
  while (!c.atEnd()) {
    // Text between elements: only IPOC and the digital-input tag carry text we read.
    if (c.peek() != '<') {
      const char* b = c.p;
      while (!c.atEnd() && c.peek() != '<') ++c.p;
      if (depth == 0) {
        for (const char* q = b; q < c.p; ++q)
          if (*q != ' ' && *q != '\n' && *q != '\r' && *q != '\t') return ParseResult::TrailingData;
        continue;
      }
      const Span text{b, static_cast<std::size_t>(c.p - b)};
      const Known k = classify(stack[depth - 1], schema);
      if (k == Known::Ipoc) {
        const char* tb = text.p;
        const char* te = text.p + text.n;
        while (tb < te && (*tb == ' ' || *tb == '\n' || *tb == '\r' || *tb == '\t')) ++tb;
        while (te > tb && (te[-1] == ' ' || te[-1] == '\n' || te[-1] == '\r' || te[-1] == '\t')) --te;
        const std::size_t n = static_cast<std::size_t>(te - tb);
        if (n == 0 || n > 20) return ParseResult::BadIpoc;
        for (std::size_t i = 0; i < n; ++i)
          if (tb[i] < '0' || tb[i] > '9') return ParseResult::BadIpoc;
        std::memcpy(out.ipoc.data(), tb, n);
        out.ipoc[n] = 0;
        out.ipoc_len = static_cast<uint8_t>(n);
      } else if (k == Known::Digin) {
        int64_t v = 0;
        if (!parseInteger(text, v)) return ParseResult::BadNumber;
        out.digin = static_cast<uint64_t>(v);
        out.has_digin = true;
      }
      continue;
    }
    if (root_closed) return ParseResult::TrailingData;
    ++c.p;  // '<'
    if (c.atEnd()) return ParseResult::Truncated;
    if (c.peek() == '/') {  // end tag
      ++c.p;
      Span name;
      if (!readName(c, name)) return c.atEnd() ? ParseResult::Truncated : ParseResult::Malformed;
      c.skipSpace();
      if (c.atEnd()) return ParseResult::Truncated;
      if (c.peek() != '>') return ParseResult::Malformed;
      ++c.p;
      if (depth == 0 || !(stack[depth - 1].n == name.n && std::memcmp(stack[depth - 1].p, name.p, name.n) == 0))
        return ParseResult::Malformed;
      --depth;
      if (depth == 0) root_closed = true;
      continue;
    }
    if (c.peek() == '!' || c.peek() == '?') {  // comment or processing instruction: skip
      while (!c.atEnd() && c.peek() != '>') ++c.p;
      if (c.atEnd()) return ParseResult::Truncated;
      ++c.p;
      continue;
    }
    Span name;
    if (!readName(c, name)) return c.atEnd() ? ParseResult::Truncated : ParseResult::Malformed;
    if (!seen_root) {
      if (!name.is("Rob")) return ParseResult::WrongRoot;
      seen_root = true;
    } else if (depth == 0) {
      return ParseResult::TrailingData;
    }
    const Known k = depth == 0 ? Known::None : classify(name, schema);
    if (depth > 0 && k == Known::None) ++out.unknown_elements;
    const bool axis = k == Known::AIPos || k == Known::ASPos;
    std::array<double, 6>* pose = k == Known::RIst ? &out.rist : k == Known::RSol ? &out.rsol
                                : k == Known::AIPos ? &out.aipos : k == Known::ASPos ? &out.aspos : nullptr;
    int pose_seen = 0;
    // Attributes.
    bool self_closing = false;
    while (true) {
      c.skipSpace();
      if (c.atEnd()) return ParseResult::Truncated;
      if (c.peek() == '/') {
        ++c.p;
        if (c.atEnd()) return ParseResult::Truncated;
        if (c.peek() != '>') return ParseResult::Malformed;
        ++c.p;
        self_closing = true;
        break;
      }
      if (c.peek() == '>') {
        ++c.p;
        break;
      }
      Span attr;
      if (!readName(c, attr)) return ParseResult::Malformed;
      c.skipSpace();
      if (c.atEnd()) return ParseResult::Truncated;
      if (c.peek() != '=') return ParseResult::Malformed;
      ++c.p;
      c.skipSpace();
      if (c.atEnd()) return ParseResult::Truncated;
      const char q = c.peek();
      if (q != '"' && q != '\'') return ParseResult::Malformed;
      ++c.p;
      const char* vb = c.p;
      while (!c.atEnd() && c.peek() != q) ++c.p;
      if (c.atEnd()) return ParseResult::Truncated;
      const Span val{vb, static_cast<std::size_t>(c.p - vb)};
      ++c.p;
      if (pose) {
        const int idx = poseIndex(attr, axis);
        if (idx >= 0) {
          if (!parseNumber(val, (*pose)[static_cast<std::size_t>(idx)])) return ParseResult::BadNumber;
          pose_seen |= 1 << idx;
        }
      } else if (k == Known::Delay && attr.is("D")) {
        if (!parseInteger(val, out.delay)) return ParseResult::BadNumber;
        out.has_delay = true;
      }
    }
    if (pose && pose_seen == 0x3F) {
      if (k == Known::RIst) out.has_rist = true;
      if (k == Known::RSol) out.has_rsol = true;
      if (k == Known::AIPos) out.has_aipos = true;
      if (k == Known::ASPos) out.has_aspos = true;
    }
    if (!self_closing) {
      if (depth >= kMaxDepth) return ParseResult::TooDeep;
      stack[depth++] = name;
    } else if (depth == 0) {
      root_closed = true;  // <Rob/>: an empty root
    }
  }
  if (!seen_root) return ParseResult::NotXml;
  if (!root_closed || depth != 0) return ParseResult::Truncated;
  if (out.ipoc_len == 0) return ParseResult::NoIpoc;
  return ParseResult::Ok;
}

}  // namespace cell::rsi

#include <cmath>
#include <cstring>

#include "kuka_rsi/rsi_message.h"

namespace cell::rsi {
namespace {

struct Out {
  char* p;
  char* end;
  bool ok = true;
  void put(const char* s, std::size_t n) {
    if (!ok || static_cast<std::size_t>(end - p) < n) {
      ok = false;
      return;
    }
    std::memcpy(p, s, n);
    p += n;
  }
  void put(const char* s) { put(s, std::strlen(s)); }
  void put(char ch) { put(&ch, 1); }
  // Fixed 6 decimals, rounded half away from zero; |v| < 1e12 (corrections are far smaller).
  void fixed6(double v) {
    if (!std::isfinite(v) || std::abs(v) >= 1e12) v = 0.0;
    const bool neg = v < 0;
    const auto scaled = static_cast<long long>(std::llround(std::abs(v) * 1e6));
    long long ip = scaled / 1000000;
    long long fp = scaled % 1000000;
    char tmp[32];
    int n = 0;
    for (int i = 0; i < 6; ++i) {
      tmp[n++] = static_cast<char>('0' + fp % 10);
      fp /= 10;
    }
    tmp[n++] = '.';
    do {
      tmp[n++] = static_cast<char>('0' + ip % 10);
      ip /= 10;
    } while (ip > 0);
    if (neg && scaled != 0) tmp[n++] = '-';
    while (n > 0) put(tmp[--n]);
  }
};

}  // namespace

std::size_t writeSen(const SenSchema& s, const SenFrame& sen, const char* ipoc, std::size_t ipoc_len, char* buf,
                     std::size_t cap) {
  Out o{buf, buf + cap};
  o.put("<Sen Type=\"");
  o.put(s.sentype.data());
  o.put("\"><");
  o.put(s.correction_tag.data());
  static const char* const kCart[6] = {" X=\"", "\" Y=\"", "\" Z=\"", "\" A=\"", "\" B=\"", "\" C=\""};
  static const char* const kAxis[6] = {" A1=\"", "\" A2=\"", "\" A3=\"", "\" A4=\"", "\" A5=\"", "\" A6=\""};
  for (int i = 0; i < 6; ++i) {
    o.put(s.axis ? kAxis[i] : kCart[i]);
    o.fixed6(sen.correction[static_cast<std::size_t>(i)]);
  }
  o.put("\"/>");
  if (s.digout_tag[0]) {
    o.put('<');
    o.put(s.digout_tag.data());
    o.put(sen.digout ? ">1</" : ">0</");
    o.put(s.digout_tag.data());
    o.put('>');
  }
  if (s.send_stop && s.stop_tag[0]) {
    o.put('<');
    o.put(s.stop_tag.data());
    o.put(sen.stop ? ">1</" : ">0</");
    o.put(s.stop_tag.data());
    o.put('>');
  }
  o.put("<IPOC>");
  o.put(ipoc, ipoc_len);
  o.put("</IPOC></Sen>");
  return o.ok ? static_cast<std::size_t>(o.p - buf) : 0;
}

}  // namespace cell::rsi

#include "hmi/hmi_access.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <sys/random.h>

#include <cctype>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <vector>

namespace cell::hmi {
namespace {

std::string hex(const unsigned char* p, std::size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (std::size_t i = 0; i < n; ++i) {
    s += d[p[i] >> 4];
    s += d[p[i] & 15];
  }
  return s;
}

bool unhex(const std::string& h, std::vector<unsigned char>& out) {
  if (h.size() % 2) return false;
  out.clear();
  auto v = [](char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (std::size_t i = 0; i < h.size(); i += 2) {
    const int a = v(h[i]), b = v(h[i + 1]);
    if (a < 0 || b < 0) return false;
    out.push_back(static_cast<unsigned char>(a * 16 + b));
  }
  return true;
}

std::vector<unsigned char> sha256(const std::string& text) {
  std::vector<unsigned char> md(EVP_MAX_MD_SIZE);
  unsigned int n = 0;
  if (EVP_Digest(text.data(), text.size(), md.data(), &n, EVP_sha256(), nullptr) != 1) throw std::runtime_error("SHA-256 failed");
  md.resize(n);
  return md;
}

}  // namespace

bool isLoopbackPeer(const std::string& ip) { return ip == "127.0.0.1" || ip == "::1" || ip == "::ffff:127.0.0.1"; }

bool isLoopbackListen(const std::string& a) { return a == "127.0.0.1" || a == "::1" || a == "[::1]" || a == "localhost"; }

std::string sha256Hex(const std::string& text) {
  const auto md = sha256(text);
  return hex(md.data(), md.size());
}

bool tokenMatches(const std::string& token, const std::string& sha256_hex) {
  std::vector<unsigned char> want;
  if (!unhex(sha256_hex, want) || want.size() != 32) return false;
  const auto got = sha256(token);
  return got.size() == want.size() && CRYPTO_memcmp(got.data(), want.data(), got.size()) == 0;
}

bool sameSecret(const std::string& a, const std::string& b) {
  return a.size() == b.size() && !a.empty() && CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

std::string credentialOf(const char* authorization, std::string& user) {
  user.clear();
  if (!authorization) return {};
  const std::string h(authorization);
  if (h.rfind("Bearer ", 0) == 0) return h.substr(7);
  if (h.rfind("Basic ", 0) != 0) return {};
  const std::string b64 = h.substr(6);
  if (b64.empty() || b64.size() > 1024 || b64.size() % 4) return {};
  std::vector<unsigned char> out(b64.size() / 4 * 3 + 1);
  const int n = EVP_DecodeBlock(out.data(), reinterpret_cast<const unsigned char*>(b64.data()), static_cast<int>(b64.size()));
  if (n < 0) return {};
  std::size_t len = static_cast<std::size_t>(n);
  // EVP_DecodeBlock counts the padding's zero bytes.
  for (std::size_t i = b64.size(); i > 0 && b64[i - 1] == '='; --i) --len;
  const std::string plain(reinterpret_cast<const char*>(out.data()), len);
  const auto colon = plain.find(':');
  if (colon == std::string::npos) return {};
  user = plain.substr(0, colon);
  return plain.substr(colon + 1);
}

Access authorize(const std::string& peer, const char* authorization, const std::string& token_sha256, std::string& user) {
  user.clear();
  if (isLoopbackPeer(peer)) return Access::Allowed;
  const std::string token = credentialOf(authorization, user);
  if (token.empty()) return Access::NeedCredential;
  if (token_sha256.empty() || !tokenMatches(token, token_sha256)) return Access::WrongCredential;
  return Access::Allowed;
}

std::string listenProblem(const std::string& listen, const std::string& token_sha256) {
  const auto colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= listen.size())
    return "'" + listen + "' is not ADDR:PORT (e.g. 127.0.0.1:8480)";
  const std::string addr = listen.substr(0, colon), port = listen.substr(colon + 1);
  for (char c : port)
    if (!std::isdigit(static_cast<unsigned char>(c))) return "'" + listen + "': the port is not a number";
  const long p = std::stol(port);
  if (p > 65535) return "'" + listen + "': the port is out of range [0, 65535] (0: any free port)";
  if (!token_sha256.empty()) {
    std::vector<unsigned char> b;
    if (!unhex(token_sha256, b) || b.size() != 32) return "hmi.token_sha256 is not 64 hex digits (cell-hmi --hash-token makes it)";
  }
  if (!isLoopbackListen(addr) && token_sha256.empty())
    return "listening on " + addr + " (beyond loopback) needs a credential: set hmi.token_sha256 (cell-hmi --hash-token makes it)";
  return {};
}

std::string randomSecret(int bytes) {
  std::vector<unsigned char> b(static_cast<std::size_t>(bytes));
  std::size_t got = 0;
  while (got < b.size()) {
    const ssize_t n = ::getrandom(b.data() + got, b.size() - got, 0);
    if (n <= 0) throw std::runtime_error("getrandom failed");
    got += static_cast<std::size_t>(n);
  }
  return hex(b.data(), b.size());
}

}  // namespace cell::hmi

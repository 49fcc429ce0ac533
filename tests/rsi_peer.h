#pragma once
// A scripted robot over real loopback UDP for endpoint tests: sends <Rob> packets from
// 127.0.0.1 and reads the answers. Sending and receiving use fixed buffers only.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <string>

namespace cell::test {

class RsiPeer {
 public:
  explicit RsiPeer(int endpoint_port) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in self{};
    self.sin_family = AF_INET;
    inet_pton(AF_INET, "127.0.0.1", &self.sin_addr);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&self), sizeof self);
    to_.sin_family = AF_INET;
    to_.sin_port = htons(static_cast<uint16_t>(endpoint_port));
    inet_pton(AF_INET, "127.0.0.1", &to_.sin_addr);
  }
  ~RsiPeer() { ::close(fd_); }
  void send(const char* data, std::size_t n) const {
    ::sendto(fd_, data, n, 0, reinterpret_cast<const sockaddr*>(&to_), sizeof to_);
  }
  void send(const std::string& s) const { send(s.data(), s.size()); }
  /// One answer within timeout_ms into buf; returns its length (0 on timeout).
  std::size_t recv(char* buf, std::size_t cap, int timeout_ms) const {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return 0;
    const ssize_t n = ::recv(fd_, buf, cap - 1, 0);
    if (n <= 0) return 0;
    buf[n] = 0;
    return static_cast<std::size_t>(n);
  }
  std::string recv(int timeout_ms) const {
    char buf[2048];
    const std::size_t n = recv(buf, sizeof buf, timeout_ms);
    return std::string(buf, n);
  }
  static std::string rob(unsigned long long ipoc, double x = 500, int delay = 0, bool rist = true) {
    char b[512];
    if (rist)
      std::snprintf(b, sizeof b,
                    "<Rob Type=\"KUKA\"><RIst X=\"%.3f\" Y=\"0.0\" Z=\"700.0\" A=\"0.0\" B=\"0.0\" C=\"180.0\"/>"
                    "<Delay D=\"%d\"/><DiL>0</DiL><IPOC>%llu</IPOC></Rob>", x, delay, ipoc);
    else
      std::snprintf(b, sizeof b,
                    "<Rob Type=\"KUKA\"><AIPos A1=\"10.0\" A2=\"-95.0\" A3=\"95.0\" A4=\"0.0\" A5=\"5.0\" A6=\"0.0\"/>"
                    "<Delay D=\"%d\"/><Tech C11=\"0.0\"/><IPOC>%llu</IPOC></Rob>", delay, ipoc);
    return b;
  }

 private:
  int fd_ = -1;
  sockaddr_in to_{};
};

inline std::string between(const std::string& s, const std::string& a, const std::string& b) {
  const auto i = s.find(a);
  if (i == std::string::npos) return "";
  const auto j = s.find(b, i + a.size());
  return j == std::string::npos ? "" : s.substr(i + a.size(), j - i - a.size());
}

}  // namespace cell::test

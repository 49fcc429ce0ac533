#include "controller/control_socket.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace cell {

ControlServer::ControlServer(std::string path, std::atomic<bool>& pause, std::atomic<bool>& stop,
                             std::function<std::string()> status)
    : path_(std::move(path)), pause_(pause), stop_(stop), status_(std::move(status)) {}

ControlServer::~ControlServer() { stop(); }

void ControlServer::start() {
  sockaddr_un addr{};
  if (path_.size() >= sizeof addr.sun_path) throw std::runtime_error("controller.control_socket: path too long: " + path_);
  fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw std::runtime_error("control socket: " + std::string(std::strerror(errno)));
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path_.c_str(), path_.size() + 1);
  ::unlink(path_.c_str());
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(fd_, 4) != 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    throw std::runtime_error("controller.control_socket: cannot listen on " + path_ + ": " + std::strerror(e));
  }
  ::chmod(path_.c_str(), 0660);
  running_.store(true);
  thread_ = std::thread([this] { run(); });
}

void ControlServer::stop() {
  if (!running_.exchange(false)) return;
  if (thread_.joinable()) thread_.join();
  ::close(fd_);
  ::unlink(path_.c_str());
}

std::string ControlServer::handle(const std::string& cmd) {
  if (cmd == "status") return status_();
  if (cmd == "pause") {
    pause_.store(true);
    return R"({"ok":true,"command":"pause"})";
  }
  if (cmd == "resume") {
    pause_.store(false);
    return R"({"ok":true,"command":"resume"})";
  }
  if (cmd == "stop") {
    stop_.store(true);
    return R"({"ok":true,"command":"stop"})";
  }
  return R"j({"ok":false,"error":"unknown command (status, pause, resume, stop)"})j";
}

void ControlServer::run() {
  while (running_.load()) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    const int c = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (c < 0) continue;
    // One short request per connection, bounded in size and time.
    std::string req;
    char buf[256];
    for (int i = 0; i < 20 && req.find('\n') == std::string::npos && req.size() < 256; ++i) {
      pollfd q{c, POLLIN, 0};
      if (::poll(&q, 1, 50) <= 0) continue;
      const ssize_t n = ::read(c, buf, sizeof buf);
      if (n <= 0) break;
      req.append(buf, static_cast<std::size_t>(n));
    }
    while (!req.empty() && (req.back() == '\n' || req.back() == '\r' || req.back() == ' ')) req.pop_back();
    const std::string resp = handle(req) + "\n";
    (void)!::write(c, resp.data(), resp.size());
    ::close(c);
  }
}

}  // namespace cell

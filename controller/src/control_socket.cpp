#include "controller/control_socket.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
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
  auto fail = [&](const std::string& why) {
    ::close(fd_);
    fd_ = -1;
    throw std::runtime_error("controller.control_socket: " + path_ + ": " + why);
  };
  // Its folder is made like the journal's (systemd's RuntimeDirectory makes /run/bincell).
  std::error_code ec;
  const auto parent = std::filesystem::path(path_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  // Only a stale socket of ours is replaced: never a file (a path set to the journal by mistake
  // must not delete it), and never the socket of a daemon that is still running.
  struct stat st {};
  if (::lstat(path_.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode)) fail("exists and is not a socket; refusing to replace it (check the path)");
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const bool live = probe >= 0 && ::connect(probe, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
    if (probe >= 0) ::close(probe);
    if (live) fail("another daemon is listening there");
    ::unlink(path_.c_str());
  }
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(fd_, 4) != 0)
    fail(std::string("cannot listen: ") + std::strerror(errno));
  if (::chmod(path_.c_str(), 0660) != 0) {
    const std::string why = std::string("cannot set mode 0660: ") + std::strerror(errno);
    ::unlink(path_.c_str());
    fail(why);
  }
  if (::stat(path_.c_str(), &st) == 0) socket_gid_ = st.st_gid;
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
    return R"({"ok":true,"command":"pause","message":"pausing: a motion on its way is held where it is (the arm decelerates within its limits), else the cell stops before its next step; status says paused then"})";
  }
  if (cmd == "resume") {
    pause_.store(false);
    return R"({"ok":true,"command":"resume","message":"resuming"})";
  }
  if (cmd == "stop") {
    stop_.store(true);
    return R"({"ok":true,"command":"stop","message":"stopping: the robot holds, then the run ends"})";
  }
  std::string names = "status, pause, resume, stop";
  for (const auto& [name, answer] : extra_) {
    if (cmd == name) return answer();
    names += ", " + name;
  }
  return std::string(R"j({"ok":false,"error":"unknown command (one of: )j") + names + ")\"}";
}

bool ControlServer::peerAllowed(int fd) const {
  // The file mode already limits who can connect; the kernel's peer credentials say it again,
  // for a socket whose directory or mode an administrator loosened.
  ucred peer{};
  socklen_t len = sizeof peer;
  if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &peer, &len) != 0) return false;
  return peer.uid == 0 || peer.uid == ::geteuid() || peer.gid == socket_gid_;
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
    // A denied peer's request is read too: closing with it unread would reset the connection
    // and lose the answer.
    const std::string resp =
        (peerAllowed(c) ? handle(req) : R"({"ok":false,"error":"not permitted: root, the daemon's user or the socket's group only"})") + "\n";
    (void)!::send(c, resp.data(), resp.size(), MSG_NOSIGNAL);  // a client that hung up early costs nothing
    ::close(c);
  }
}

std::string controlRequest(const std::string& path, const std::string& cmd, int timeout_ms) {
  sockaddr_un addr{};
  if (path.size() >= sizeof addr.sun_path) throw std::runtime_error(path + ": socket path too long");
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    const int e = errno;
    ::close(fd);
    throw std::runtime_error("cannot connect to " + path + ": " + std::strerror(e) +
                             (e == ENOENT || e == ECONNREFUSED ? " (is cell-controller running with this controller.control_socket?)" : ""));
  }
  const std::string line = cmd + "\n";
  (void)!::send(fd, line.data(), line.size(), MSG_NOSIGNAL);
  std::string resp;
  char buf[4096];
  pollfd p{fd, POLLIN, 0};
  while (resp.find('\n') == std::string::npos && ::poll(&p, 1, timeout_ms) > 0) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) break;
    resp.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  if (resp.empty()) throw std::runtime_error(path + ": no answer within " + std::to_string(timeout_ms) + " ms");
  return resp;
}

}  // namespace cell

#pragma once
// The local control socket (Unix stream socket, mode 0660): one command per line —
// status, pause, resume, stop and those added with addCommand() — answered with one JSON line. Its own thread; nothing from
// the network controls the cell. It replaces only a stale socket (never a file, never the socket
// of a running daemon) and answers only root, the daemon's own user and the socket's group
// (SO_PEERCRED).
#include <sys/types.h>

#include <atomic>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace cell {

/// The client's side: one command, the daemon's one JSON line back. Throws std::runtime_error
/// naming the socket (cannot connect, with a hint; no answer within `timeout_ms`).
std::string controlRequest(const std::string& path, const std::string& cmd, int timeout_ms = 2000);

class ControlServer {
 public:
  /// `status()` returns the status JSON (called on the control thread).
  ControlServer(std::string path, std::atomic<bool>& pause, std::atomic<bool>& stop, std::function<std::string()> status);
  ~ControlServer();
  /// One more command (before start()): `answer()` returns its JSON line (control thread).
  void addCommand(const std::string& name, std::function<std::string()> answer) { extra_.emplace_back(name, std::move(answer)); }
  /// Bind and listen; throws std::runtime_error naming the path and the reason on failure.
  void start();
  void stop();

 private:
  void run();
  bool peerAllowed(int fd) const;
  std::string handle(const std::string& cmd);
  std::string path_;
  std::atomic<bool>& pause_;
  std::atomic<bool>& stop_;
  std::function<std::string()> status_;
  std::vector<std::pair<std::string, std::function<std::string()>>> extra_;
  int fd_ = -1;
  gid_t socket_gid_ = 0;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace cell

#pragma once
// cell-hmi's HTTP side (civetweb): the page and its assets, a live stream of every cell's state
// (server-sent events), the pictures, and pause / resume / stop passed on to each daemon's
// control socket. It holds no robot logic and never talks to the controller other than through
// that socket; it only reads the telemetry.
#include <atomic>
#include <memory>
#include <string>
#include <vector>

#include "controller/hmi_config.h"
#include "hmi/hmi_feed.h"

struct mg_context;
struct mg_connection;

namespace cell::hmi {

class HmiServer {
 public:
  /// `cells` are started by the caller. Throws std::runtime_error when the listen address is
  /// refused (see listenProblem) or cannot be bound.
  HmiServer(const HmiConfig& cfg, std::vector<CellFeed*> cells);
  ~HmiServer();
  HmiServer(const HmiServer&) = delete;
  HmiServer& operator=(const HmiServer&) = delete;

  /// The port actually bound (the one chosen by the kernel when hmi.listen gives port 0).
  int port() const { return port_; }
  uint64_t controlRequests() const { return controls_.load(); }

  // civetweb's callbacks (public for the C trampolines).
  int handleAsset(mg_connection* c);
  int handleApi(mg_connection* c);

 private:
  bool admitted(mg_connection* c, std::string& user);
  void stream(mg_connection* c);
  void control(mg_connection* c, const std::string& peer, const std::string& user);
  HmiConfig cfg_;
  std::vector<CellFeed*> cells_;
  std::string csrf_;
  mg_context* ctx_ = nullptr;
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::atomic<int> streams_{0};
  std::atomic<uint64_t> controls_{0};
};

}  // namespace cell::hmi

#pragma once
// cell-hmi's settings (the operator's web page): where it listens, the credential that a
// listener beyond loopback requires, and the cells it shows. The HMI is its own process; the
// controller never reads this section.
#include <string>
#include <vector>

namespace cell {

/// One cell on the page: its telemetry (LCM URL and channel prefix) and its control socket.
struct HmiCell {
  std::string name;
  std::string lcm_url;         ///< "" = telemetry.lcm_url
  std::string channel_prefix;  ///< "" = telemetry.channel_prefix
  std::string control_socket;  ///< "" = controller.control_socket
  template <class V>
  void visit(V& v) {
    v("name", name);
    v("lcm_url", lcm_url);
    v("channel_prefix", channel_prefix);
    v("control_socket", control_socket);
  }
};

struct HmiConfig {
  /// ADDR:PORT. Loopback (127.0.0.1, [::1], localhost) needs no credential; any other address
  /// is refused at start unless token_sha256 is set.
  std::string listen = "127.0.0.1:8480";
  /// SHA-256 (64 hex digits) of the operator's token; "" = none. Requests from other than
  /// loopback must carry the token (HTTP Basic with it as the password, or a Bearer header).
  std::string token_sha256;
  double update_hz = 20;  ///< the most live updates per second sent to each page
  int max_clients = 16;   ///< pages streaming at once (each holds one server thread)
  /// The cells shown; empty = one cell, this config's own (telemetry and control socket).
  std::vector<HmiCell> cells;
  template <class V>
  void visit(V& v) {
    v("listen", listen);
    v("token_sha256", token_sha256);
    v("update_hz", update_hz, 0.5, 60.0);
    v("max_clients", max_clients, 1, 256);
    v("cells", cells);
  }
};

}  // namespace cell

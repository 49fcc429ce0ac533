// cell-hmi: the operator's web page. Reads the cells' LCM telemetry, serves one page with live
// updates (server-sent events), the camera view with the detections and the top view of the
// last scan, and passes pause / resume / stop to each daemon's control socket. Its own
// process: nothing it does can block a controller.
#include <malloc.h>

#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "common/cli.h"
#include "controller/config_loader.h"
#include "hmi/hmi_access.h"
#include "hmi/hmi_feed.h"
#include "hmi/hmi_server.h"
#include "io/output_path.h"

namespace {

std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop.store(true); }

int toolMain(int argc, char** argv) {
  using namespace cell;
  cli::Command cmd("cell-hmi",
                   "The operator's web page: every cell's state, pictures and controls (pause, resume, stop) on one page, "
                   "from the cells' LCM telemetry and control sockets.");
  cmd.withConfig();
  std::string url, listen, port_file;
  bool hash = false;
  cmd.option("--lcm-url", url, "LCM URL of the cells that name none (default: telemetry.lcm_url)");
  cmd.option("--listen", listen, "ADDR:PORT to serve on (default: hmi.listen; port 0: any free port)");
  cmd.path("--port-file", port_file, "write the port served on here once listening", cli::PathKind::Output);
  cmd.flag("--hash-token", hash, "read a token from stdin, print its SHA-256 for hmi.token_sha256, and exit");
  cmd.parse(argc, argv);
  if (hash) {
    std::string token;
    std::getline(std::cin, token);
    if (token.size() < 12) {
      std::fprintf(stderr, "cell-hmi: the token must have at least 12 characters\n");
      return 2;
    }
    std::printf("%s\n", hmi::sha256Hex(token).c_str());
    return 0;
  }
  // Few malloc arenas: the server's threads draw pictures in turn, and an arena per thread would
  // keep each one's peak.
  mallopt(M_ARENA_MAX, 2);
  const CellConfig cfg = loadConfigOrExit(cmd.common(), "cell-hmi");
  HmiConfig hc = cfg.hmi;
  if (!listen.empty()) hc.listen = listen;
  const std::string problem = hmi::listenProblem(hc.listen, hc.token_sha256);
  if (!problem.empty()) {
    std::fprintf(stderr, "cell-hmi: %s\n", problem.c_str());
    return 2;
  }
  std::vector<HmiCell> cells = hc.cells;
  if (cells.empty()) cells.push_back({"cell", "", "", ""});
  std::vector<std::unique_ptr<hmi::CellFeed>> feeds;
  std::vector<hmi::CellFeed*> ptrs;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    const HmiCell& c = cells[i];
    const std::string u = !c.lcm_url.empty() ? c.lcm_url : !url.empty() ? url : cfg.telemetry.lcm_url;
    if (u.rfind("memq://", 0) == 0) {
      std::fprintf(stderr, "cell-hmi: %s is in-process only; give the daemon's LCM URL (udpm://...)\n", u.c_str());
      return 2;
    }
    const std::string name = c.name.empty() ? "cell " + std::to_string(i + 1) : c.name;
    feeds.push_back(std::make_unique<hmi::CellFeed>(name, u, c.channel_prefix.empty() ? cfg.telemetry.channel_prefix : c.channel_prefix,
                                                    c.control_socket.empty() ? cfg.controller.control_socket : c.control_socket));
    ptrs.push_back(feeds.back().get());
  }
  for (auto& f : feeds) f->start();
  hmi::HmiServer server(hc, ptrs);
  std::fprintf(stderr, "cell-hmi: serving %zu cell%s on %s (port %d)\n", feeds.size(), feeds.size() == 1 ? "" : "s", hc.listen.c_str(),
               server.port());
  if (!port_file.empty()) io::writeText(port_file, std::to_string(server.port()) + "\n");
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  while (!g_stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::fprintf(stderr, "cell-hmi: stopping\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-hmi", [&] { return toolMain(argc, argv); });
}

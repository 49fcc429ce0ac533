// cell-monitor: live terminal dashboard of the cell's LCM telemetry (ncurses). With --once it
// waits for one full status set (state, RSI health, detections) and prints it as JSON.
#include <curses.h>
#include <signal.h>

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <vector>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <lcm/lcm-cpp.hpp>

#include "controller/config_loader.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "monitor/dashboard.h"
#include "monitor/telemetry_model.h"

using namespace cell;

namespace {
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop.store(true); }

int64_t nowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// Each line drawn whole and cleared to its end, so nothing of an older, longer screen stays.
void draw(const std::vector<monitor::DashLine>& lines) {
  const int rows = getmaxy(stdscr);
  for (int r = 0; r < rows; ++r) {
    move(r, 0);
    if (static_cast<std::size_t>(r) < lines.size()) {
      const auto& l = lines[static_cast<std::size_t>(r)];
      const int attr = l.style == monitor::DashLine::Alarm ? (A_BOLD | A_REVERSE) : l.style == monitor::DashLine::Bold ? A_BOLD : A_NORMAL;
      attron(attr);
      addnstr(l.text.c_str(), getmaxx(stdscr) - 1);
      attroff(attr);
    }
    clrtoeol();
  }
  refresh();
}
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("cell-monitor", "Live dashboard of a running cell from its LCM telemetry (q quits); --once writes one full status as JSON.");
  cmd.withConfig();
  std::string url, json_out;
  bool once = false;
  double timeout_s = 30, stale_after_s = 3;
  std::string log_path = "/tmp/cell-monitor-" + std::to_string(::getuid()) + ".log";
  cmd.option("--lcm-url", url, "LCM URL (default: telemetry.lcm_url)");
  cmd.flag("--once", once, "wait for one full status, write it (--json) and exit");
  cmd.path("--json", json_out, "with --once: write the status here", cell::cli::PathKind::Output);
  cmd.option("--timeout", timeout_s, "with --once: give up after S seconds", {0.1, 86400});
  cmd.option("--stale-after", stale_after_s, "no message for S seconds: say the telemetry has stopped", {0.5, 3600});
  cmd.path("--log", log_path, "the dashboard's own warnings (LCM's among them) go here, not over the screen",
           cell::cli::PathKind::Output);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  if (once && json_out.empty()) cmd.fail("--once needs --json OUT");
  const CellConfig cfg = loadConfigOrExit(common, "cell-monitor");
  if (url.empty()) url = cfg.telemetry.lcm_url;
  if (url == "memq://") {
    std::fprintf(stderr, "cell-monitor: %s is in-process only; give the daemon's --lcm-url (udpm://...)\n", url.c_str());
    return 2;
  }
  // The dashboard owns the terminal: LCM's own warnings (a small UDP receive buffer, say)
  // would be printed over it, so stderr goes to the log from here on.
  int saved_stderr = -1;
  if (!once) {
    std::fflush(stderr);
    saved_stderr = ::dup(2);
    const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) throw std::runtime_error(log_path + ": cannot open the log: " + std::strerror(errno));
    ::dup2(fd, 2);
    ::close(fd);
  }
  auto restoreStderr = [&] {
    if (saved_stderr < 0) return;
    std::fflush(stderr);
    ::dup2(saved_stderr, 2);
    ::close(saved_stderr);
    saved_stderr = -1;
  };
  lcm::LCM bus(url);
  if (!bus.good()) {
    restoreStderr();
    std::fprintf(stderr, "cell-monitor: cannot open LCM at %s (see %s)\n", url.c_str(), once ? "above" : log_path.c_str());
    return 2;
  }
  monitor::TelemetryModel model(cfg.telemetry.channel_prefix);
  bus.subscribeFunction(cfg.telemetry.channel_prefix + ".*",
                        +[](const lcm::ReceiveBuffer* rb, const std::string& ch, monitor::TelemetryModel* m) {
                          m->feed(ch, rb->data, static_cast<int>(rb->data_size), nowNs());
                        },
                        &model);
  signal(SIGINT, onSignal);
  signal(SIGTERM, onSignal);
  const auto t0 = std::chrono::steady_clock::now();
  if (once) {
    while (!g_stop.load() && !model.fullStatus() &&
           std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(timeout_s))
      bus.handleTimeout(100);
    if (!model.fullStatus()) {
      std::fprintf(stderr, "cell-monitor: no status (state and RSI health) within %.0f s on %s: is the cell running, publishing there?\n",
                   timeout_s, url.c_str());
      return 1;
    }
    // The detections of the last scan are included when one arrives within a second more.
    const auto t1 = std::chrono::steady_clock::now();
    while (!g_stop.load() && !model.has("DETECTIONS") && std::chrono::steady_clock::now() - t1 < std::chrono::seconds(1)) bus.handleTimeout(100);
    const auto j = model.statusJson(nowNs());
    cell::io::writeText(json_out, j.dump(1) + "\n");
    std::cout << j.dump(1) << std::endl;
    return 0;
  }
  initscr();
  cbreak();
  noecho();
  nodelay(stdscr, TRUE);
  curs_set(0);
  auto next = std::chrono::steady_clock::now();
  bool all_events = false;
  while (!g_stop.load()) {
    bus.handleTimeout(50);
    const int key = getch();
    if (key == 'q') break;
    if (key == 'e') all_events = !all_events;
    if (std::chrono::steady_clock::now() >= next) {
      draw(monitor::dashboard(model, url, nowNs(), std::time(nullptr), stale_after_s, all_events));
      next = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
    }
  }
  endwin();
  restoreStderr();
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-monitor", [&] { return toolMain(argc, argv); });
}

// cell-monitor: live terminal dashboard of the cell's LCM telemetry (ncurses). With --once it
// waits for one full status set (state, RSI health, detections) and prints it as JSON.
#include <curses.h>
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <lcm/lcm-cpp.hpp>

#include "controller/config_loader.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "monitor/telemetry_model.h"

using namespace cell;

namespace {
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop.store(true); }

void draw(const monitor::TelemetryModel& m, const std::string& url) {
  erase();
  int row = 0;
  attron(A_BOLD);
  mvprintw(row++, 0, "bincell monitor  %s   (q quits)", url.c_str());
  attroff(A_BOLD);
  const auto st = m.statusJson();
  mvprintw(row++, 0, "state %-18s for %7.1f s   picked %d / %d   success %.0f %% of %zu picks", m.state.c_str(),
           st["time_in_state_s"].get<double>(), m.picked, m.objects, 100.0 * st["success_rate"].get<double>(), m.picks.size());
  if (!m.why.empty()) mvprintw(row++, 0, "  why: %.100s", m.why.c_str());
  ++row;
  if (!m.rsi.empty()) {
    const auto& r = m.rsi.back();
    mvprintw(row++, 0, "RSI link %s  packets %lld  answered %lld  late %lld  parse errors %lld  max reply %.0f us  p99 <= %.0f us",
             r.link_up ? "UP" : "DOWN", static_cast<long long>(r.packets), static_cast<long long>(r.answered),
             static_cast<long long>(r.late_seen), static_cast<long long>(r.parse_errors), r.max_reply_us, r.p99_reply_us);
    mvprintw(row++, 0, "         standby answered %lld  covered %lld  duplicates %lld  IPOC gaps %lld  link losses %lld  send errors %lld",
             static_cast<long long>(r.standby_answered), static_cast<long long>(r.covered), static_cast<long long>(r.duplicates),
             static_cast<long long>(r.ipoc_gaps), static_cast<long long>(r.link_losses), static_cast<long long>(r.send_errors));
    int64_t peak = 1;
    for (auto h : r.hist) peak = std::max(peak, h);
    for (int i = 0; i < 12; ++i) {
      const int bar = static_cast<int>(40.0 * static_cast<double>(r.hist[static_cast<std::size_t>(i)]) / static_cast<double>(peak));
      mvprintw(row++, 2, "%6d us |%-40s| %lld", 1 << (i + 1), std::string(static_cast<std::size_t>(bar), '#').c_str(),
               static_cast<long long>(r.hist[static_cast<std::size_t>(i)]));
    }
  } else {
    mvprintw(row++, 0, "RSI: no health message yet");
  }
  ++row;
  mvprintw(row++, 0, "perception:");
  for (const auto& [k, v] : m.stage_ms) mvprintw(row - 1, 13 + 0, "%s", ""), printw(" %s %.1f ms ", k.c_str(), v);
  mvprintw(row++, 0, "last detections (%zu):", m.detections.size());
  for (std::size_t i = 0; i < m.detections.size() && i < 8; ++i) {
    const auto& d = m.detections[i];
    mvprintw(row++, 2, "%-9s r %5.1f mm  at %6.3f %6.3f %6.3f  approach %5.2f %5.2f %5.2f  %s", d.kind.c_str(), d.radius_m * 1e3,
             d.centroid[0], d.centroid[1], d.centroid[2], d.normal[0], d.normal[1], d.normal[2], d.graspable ? "" : "not graspable");
  }
  ++row;
  mvprintw(row++, 0, "last events:");
  for (std::size_t i = m.events.size() > 6 ? m.events.size() - 6 : 0; i < m.events.size(); ++i)
    mvprintw(row++, 2, "%-7s %.110s", m.events[i].level.c_str(), m.events[i].text.c_str());
  refresh();
}
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("cell-monitor", "Live dashboard of a running cell from its LCM telemetry (q quits); --once writes one full status as JSON.");
  cmd.withConfig();
  std::string url, json_out;
  bool once = false;
  double timeout_s = 30;
  cmd.option("--lcm-url", url, "LCM URL (default: telemetry.lcm_url)");
  cmd.flag("--once", once, "wait for one full status, write it (--json) and exit");
  cmd.path("--json", json_out, "with --once: write the status here", cell::cli::PathKind::Output);
  cmd.option("--timeout", timeout_s, "with --once: give up after S seconds", {0.1, 86400});
  cmd.parse(argc, argv);
  auto common = cmd.common();

  if (once && json_out.empty()) cmd.fail("--once needs --json OUT");
  const CellConfig cfg = loadConfigOrExit(common, "cell-monitor");
  if (url.empty()) url = cfg.telemetry.lcm_url;
  if (url == "memq://") {
    std::fprintf(stderr, "cell-monitor: %s is in-process only; give the daemon's --lcm-url (udpm://...)\n", url.c_str());
    return 2;
  }
  lcm::LCM bus(url);
  if (!bus.good()) {
    std::fprintf(stderr, "cell-monitor: cannot open LCM at %s\n", url.c_str());
    return 2;
  }
  monitor::TelemetryModel model(cfg.telemetry.channel_prefix);
  bus.subscribeFunction(cfg.telemetry.channel_prefix + ".*",
                        +[](const lcm::ReceiveBuffer* rb, const std::string& ch, monitor::TelemetryModel* m) { m->feed(ch, rb->data, static_cast<int>(rb->data_size)); },
                        &model);
  signal(SIGINT, onSignal);
  signal(SIGTERM, onSignal);
  const auto t0 = std::chrono::steady_clock::now();
  if (once) {
    while (!g_stop.load() && !model.fullStatus() &&
           std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(timeout_s))
      bus.handleTimeout(100);
    if (!model.fullStatus()) {
      std::fprintf(stderr, "cell-monitor: no full status (state, RSI, detections) within %.0f s on %s\n", timeout_s, url.c_str());
      return 1;
    }
    const auto j = model.statusJson();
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
  while (!g_stop.load()) {
    bus.handleTimeout(50);
    if (getch() == 'q') break;
    if (std::chrono::steady_clock::now() >= next) {
      draw(model, url);
      next += std::chrono::milliseconds(200);
    }
  }
  endwin();
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-monitor", [&] { return toolMain(argc, argv); });
}

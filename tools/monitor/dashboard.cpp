#include "monitor/dashboard.h"

#include "common/clock.h"

#include <algorithm>
#include <cstdarg>
#include <cstdio>

namespace cell::monitor {
namespace {

std::string fmt(const char* f, ...) __attribute__((format(printf, 1, 2)));
std::string fmt(const char* f, ...) {
  char b[512];
  va_list ap;
  va_start(ap, f);
  std::vsnprintf(b, sizeof b, f, ap);
  va_end(ap);
  return b;
}

}  // namespace

std::vector<DashLine> dashboard(const TelemetryModel& m, const std::string& url, int64_t now, std::time_t wall_now, double stale_after_s,
                               bool all_events) {
  std::vector<DashLine> out;
  auto line = [&](std::string text, DashLine::Style style = DashLine::Plain) { out.push_back({std::move(text), style}); };
  const double silent = m.silenceS(now);
  line(fmt("bincell monitor  %s   q quits, e all events", url.c_str()), DashLine::Bold);
  if (silent < 0) {
    line("waiting for telemetry ... (is the cell running, publishing on this URL?)", DashLine::Bold);
    return out;
  }
  const bool stale = silent > stale_after_s;
  if (stale)
    line(fmt("NO TELEMETRY since %s (%.0f s): the cell has stopped or its telemetry is cut; what follows is its last word",
             wallTimeText(wall_now - static_cast<std::time_t>(silent), false, "%H:%M:%S").c_str(), silent),
         DashLine::Alarm);
  const auto st = m.statusJson(now);
  line(fmt("state %-18s for %7.1f s   picked %d / %d   %.0f picks/h   cycle %.1f s   first try ok %.0f %% of %zu", m.state.c_str(),
           st["time_in_state_s"].get<double>(), m.picked, m.objects, m.picksPerHour(), m.cycleSMedian(),
           100.0 * st["success_rate"].get<double>(), m.picks.size()),
       m.state == "Fault" ? DashLine::Bold : DashLine::Plain);
  if (!m.why.empty()) line(fmt("  %s %.110s", m.state == "Fault" ? "FAULT:" : "why:", m.why.c_str()), m.state == "Fault" ? DashLine::Bold : DashLine::Plain);
  if (!m.picks.empty()) {
    const auto& p = m.picks.back();
    line(fmt("  last pick: %s %s, %d attempt%s, %.1f s, r %.1f mm", p.success ? "ok" : "FAILED", p.kind.c_str(), p.attempts,
             p.attempts == 1 ? "" : "s", p.pick_s, p.radius_m * 1e3));
  }
  line("");
  if (!m.rsi.empty()) {
    const auto& r = m.rsi.back();
    const std::string link = stale ? std::string("last seen ") + (r.link_up ? "up" : "DOWN") : r.link_up ? "UP" : "DOWN";
    line(fmt("RSI link %s  packets %lld  answered %lld  late %lld  parse errors %lld  max reply %.0f us  p99 <= %.0f us", link.c_str(),
             static_cast<long long>(r.packets), static_cast<long long>(r.answered), static_cast<long long>(r.late_seen),
             static_cast<long long>(r.parse_errors), r.max_reply_us, r.p99_reply_us),
         r.link_up && !stale ? DashLine::Plain : DashLine::Bold);
    line(fmt("         standby answered %lld  covered %lld  duplicates %lld  IPOC gaps %lld  link losses %lld  send errors %lld",
             static_cast<long long>(r.standby_answered), static_cast<long long>(r.covered), static_cast<long long>(r.duplicates),
             static_cast<long long>(r.ipoc_gaps), static_cast<long long>(r.link_losses), static_cast<long long>(r.send_errors)));
    int64_t peak = 1;
    for (auto h : r.hist) peak = std::max(peak, h);
    for (int i = 0; i < 12; ++i) {
      const int bar = static_cast<int>(40.0 * static_cast<double>(r.hist[static_cast<std::size_t>(i)]) / static_cast<double>(peak));
      line(fmt("  %6d us |%-40s| %lld", 1 << (i + 1), std::string(static_cast<std::size_t>(bar), '#').c_str(),
               static_cast<long long>(r.hist[static_cast<std::size_t>(i)])));
    }
  } else {
    line("RSI: no health message yet");
  }
  line("");
  std::string stages = "perception:";
  for (const auto& [k, v] : m.stage_ms) stages += fmt("  %s %.1f ms", k.c_str(), v);
  line(stages);
  line(fmt("last detections (%zu):", m.detections.size()));
  for (std::size_t i = 0; i < m.detections.size() && i < 8; ++i) {
    const auto& d = m.detections[i];
    line(fmt("  %2zu %-9s r %5.1f mm  at %6.3f %6.3f %6.3f  approach %5.2f %5.2f %5.2f  %s", i, d.kind.c_str(), d.radius_m * 1e3,
             d.centroid[0], d.centroid[1], d.centroid[2], d.normal[0], d.normal[1], d.normal[2], d.graspable ? "" : "not graspable"));
  }
  line("");
  line(all_events ? "events (all):" : "last events:");
  const std::size_t shown = all_events ? 40 : 6;
  for (std::size_t i = m.events.size() > shown ? m.events.size() - shown : 0; i < m.events.size(); ++i)
    line(fmt("  %-7s %.110s", m.events[i].level.c_str(), m.events[i].text.c_str()),
         m.events[i].level == "error" ? DashLine::Bold : DashLine::Plain);
  return out;
}


}  // namespace cell::monitor

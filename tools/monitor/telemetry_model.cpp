#include "telemetry_model.h"

#include <algorithm>
#include <bincell/cell_state_t.hpp>
#include <bincell/cloud_t.hpp>
#include <bincell/detections_t.hpp>
#include <bincell/event_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <bincell/view_t.hpp>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <cstdio>

namespace cell::monitor {
namespace {

template <class Msg>
bool decode(const void* data, int size, Msg& m) {
  return m.decode(data, 0, size) == size;
}
std::array<double, 3> arr3(const double* v) { return {v[0], v[1], v[2]}; }
double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

bool decodeJpeg(const std::vector<uint8_t>& bytes, int width, int height, std::vector<uint8_t>& out) {
  if (bytes.empty()) return false;
  const cv::Mat img = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
  if (img.empty() || img.cols != width || img.rows != height || !img.isContinuous()) return false;
  out.assign(img.data, img.data + static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
  return true;
}

double histQuantileUs(const std::array<int64_t, 16>& hist, double p) {
  int64_t total = 0;
  for (auto h : hist) total += h;
  if (total == 0) return 0;
  const double want = p * static_cast<double>(total);
  int64_t acc = 0;
  for (std::size_t i = 0; i < hist.size(); ++i) {
    acc += hist[i];
    if (static_cast<double>(acc) >= want) return std::ldexp(1.0, static_cast<int>(i) + 1);
  }
  return std::ldexp(1.0, 16);
}

bool TelemetryModel::feed(const std::string& channel, const void* data, int size, int64_t rx_ns) {
  if (channel.rfind(prefix_, 0) != 0) return false;
  if (rx_ns > 0) last_rx_ns = rx_ns;
  const std::string type = channel.substr(prefix_.size());
  bool ok = false;
  if (type == "STATE") {
    bincell::cell_state_t m{};
    if ((ok = decode(data, size, m))) {
      const bool changed = m.state != state;  // the daemon repeats the state: only a change starts its clock
      if (changed) state_since_utime = m.utime;
      state = m.state;
      previous = m.previous;
      why = m.why;
      picked = m.picked;
      objects = m.objects;
      last_utime = m.utime;
      if (changed && m.state == "Fault") events.push_back({m.utime, "error", "fault: " + m.why});
    }
  } else if (type == "PICK") {
    bincell::pick_result_t m{};
    if ((ok = decode(data, size, m))) {
      picks.push_back({m.utime, m.success != 0, m.kind, arr3(m.centroid_m), arr3(m.normal), m.radius_m, m.attempts, m.pick_s});
      if (!m.success)
        events.push_back({m.utime, "warning", "pick failed after " + std::to_string(m.attempts) + " attempts (" + m.kind + ")"});
      last_utime = m.utime;
    }
  } else if (type == "DETECTIONS") {
    bincell::detections_t m;
    if ((ok = decode(data, size, m))) {
      detections.clear();
      for (const auto& d : m.items) {
        DetectionRow row{d.kind, arr3(d.centroid_m), arr3(d.axis), arr3(d.normal), d.radius_m, d.length_m, d.graspable != 0, {}, d.refusal};
        std::copy(d.centroid_cov, d.centroid_cov + 9, row.centroid_cov.begin());
        detections.push_back(row);
      }
      stage_ms.clear();
      for (int i = 0; i < m.stages; ++i) stage_ms.emplace_back(m.stage[static_cast<std::size_t>(i)], m.stage_ms[static_cast<std::size_t>(i)]);
      last_utime = m.utime;
    }
  } else if (type == "RSI") {
    bincell::rsi_health_t m{};
    if ((ok = decode(data, size, m))) {
      RsiSample s;
      s.utime = m.utime;
      s.link_up = m.link_up;
      s.packets = m.packets;
      s.answered = m.answered;
      s.late_seen = m.late_seen;
      s.parse_errors = m.parse_errors;
      s.standby_answered = m.standby_answered;
      s.covered = m.covered;
      s.duplicates = m.duplicates;
      s.ipoc_gaps = m.ipoc_gaps;
      s.link_losses = m.link_losses;
      s.send_errors = m.send_errors;
      s.max_reply_us = m.max_reply_us;
      std::copy(m.reply_hist, m.reply_hist + 16, s.hist.begin());
      s.p99_reply_us = histQuantileUs(s.hist, 0.99);
      rsi.push_back(s);
      if (max_rsi > 0 && rsi.size() > max_rsi + max_rsi / 4) rsi.erase(rsi.begin(), rsi.begin() + static_cast<std::ptrdiff_t>(rsi.size() - max_rsi));
      last_utime = m.utime;
    }
  } else if (type == "VIEW") {
    bincell::view_t m{};
    ok = decode(data, size, m) && m.width > 0 && m.height > 0;
    std::vector<uint8_t> pixels;
    if (ok && m.encoding == "raw") {
      ok = m.n == m.width * m.height;
      pixels.assign(m.data.begin(), m.data.end());
    } else if (ok) {
      ok = decodeJpeg(m.data, m.width, m.height, pixels);
    }
    if (ok) {
      view.utime = m.utime;
      view.width = m.width;
      view.height = m.height;
      view.scale = m.scale;
      view.fx = m.fx;
      view.fy = m.fy;
      view.cx = m.cx;
      view.cy = m.cy;
      std::copy(m.dist, m.dist + 5, view.dist.begin());
      std::copy(m.T_B_C, m.T_B_C + 16, view.T_B_C.begin());
      view.data = std::move(pixels);
    }
  } else if (type == "CLOUD") {
    bincell::cloud_t m{};
    // An empty cloud (the bin is empty) keeps the last one with points for the pictures.
    if ((ok = decode(data, size, m)) && m.n > 0) {
      cloud.utime = m.utime;
      cloud.x = m.x;
      cloud.y = m.y;
      cloud.z = m.z;
      cloud.label = m.label;
      cloud.total = m.total;
    }
  } else if (type == "EVENT") {
    bincell::event_t m;
    if ((ok = decode(data, size, m))) events.push_back({m.utime, m.level, m.text});
  } else {
    return false;
  }
  if (!ok) {
    ++undecodable;
    return false;
  }
  ++counts[type];
  if (events.size() > 200) events.erase(events.begin(), events.begin() + 100);
  return true;
}

double TelemetryModel::picksPerHour() const {
  std::vector<int64_t> t;
  for (const auto& p : picks)
    if (p.success) t.push_back(p.utime);
  if (t.size() < 2) return 0;
  const std::size_t first = t.size() > 10 ? t.size() - 10 : 0;
  const double span_s = static_cast<double>(t.back() - t[first]) * 1e-6;
  return span_s > 0 ? 3600.0 * static_cast<double>(t.size() - 1 - first) / span_s : 0.0;
}

double TelemetryModel::cycleSMedian() const {
  std::vector<double> c;
  int64_t prev = 0;
  for (const auto& p : picks) {
    if (!p.success) continue;
    if (prev) c.push_back(static_cast<double>(p.utime - prev) * 1e-6);
    prev = p.utime;
  }
  return median(c);
}

nlohmann::json TelemetryModel::statusJson(int64_t now_ns) const {
  nlohmann::json dets = nlohmann::json::array();
  for (const auto& d : detections)
    dets.push_back({{"kind", d.kind}, {"centroid_m", d.centroid}, {"approach_normal", d.normal}, {"radius_m", d.radius_m},
                    {"graspable", d.graspable}, {"centroid_sd_mm", {std::sqrt(d.centroid_cov[0]) * 1e3, std::sqrt(d.centroid_cov[4]) * 1e3,
                                                                    std::sqrt(d.centroid_cov[8]) * 1e3}}});
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [k, v] : stage_ms) stages[k] = v;
  int ok = 0;
  for (const auto& p : picks) ok += p.success ? 1 : 0;
  nlohmann::json j = {{"state", state},
                      {"time_in_state_s", static_cast<double>(last_utime - state_since_utime) * 1e-6},
                      {"picked", picked},
                      {"objects", objects},
                      {"picks_seen", picks.size()},
                      {"success_rate", picks.empty() ? 0.0 : static_cast<double>(ok) / static_cast<double>(picks.size())},
                      {"detections", dets},
                      {"stage_ms", stages}};
  if (!rsi.empty()) {
    const auto& r = rsi.back();
    j["rsi"] = {{"link_up", r.link_up},     {"packets", r.packets},       {"answered", r.answered},
                {"late_seen", r.late_seen}, {"max_reply_us", r.max_reply_us}, {"p99_reply_us", r.p99_reply_us},
                {"standby_answered", r.standby_answered}, {"covered", r.covered}, {"duplicates", r.duplicates},
                {"ipoc_gaps", r.ipoc_gaps}, {"link_losses", r.link_losses}, {"send_errors", r.send_errors},
                {"reply_hist", r.hist}};
  }
  nlohmann::json ev = nlohmann::json::array();
  for (std::size_t i = events.size() > 10 ? events.size() - 10 : 0; i < events.size(); ++i)
    ev.push_back({{"level", events[i].level}, {"text", events[i].text}});
  j["last_events"] = ev;
  j["picks_per_hour"] = picksPerHour();
  j["cycle_s_median"] = cycleSMedian();
  if (!picks.empty()) {
    const auto& p = picks.back();
    j["last_pick"] = {{"success", p.success}, {"kind", p.kind}, {"attempts", p.attempts}, {"pick_s", p.pick_s}, {"radius_m", p.radius_m}};
  }
  if (state == "Fault") j["fault"] = why;
  if (now_ns > 0) j["telemetry_silent_s"] = silenceS(now_ns);
  return j;
}

nlohmann::json TelemetryModel::summaryJson() const {
  nlohmann::json rows = nlohmann::json::array();
  std::vector<double> pick_s, cycle_s;
  int ok = 0;
  int64_t prev_ok = 0;
  for (std::size_t i = 0; i < picks.size(); ++i) {
    const auto& p = picks[i];
    rows.push_back({{"n", i + 1}, {"t_s", picks.empty() ? 0.0 : static_cast<double>(p.utime - picks.front().utime) * 1e-6},
                    {"success", p.success}, {"kind", p.kind}, {"radius_m", p.radius_m}, {"attempts", p.attempts},
                    {"pick_s", p.pick_s}, {"centroid_m", p.centroid}});
    if (p.success) {
      ++ok;
      pick_s.push_back(p.pick_s);
      if (prev_ok) cycle_s.push_back(static_cast<double>(p.utime - prev_ok) * 1e-6);
      prev_ok = p.utime;
    }
  }
  double max_reply = 0;
  int64_t late = 0, covered = 0, send_errors = 0;
  int link_drops = 0;
  for (std::size_t i = 0; i < rsi.size(); ++i) {
    max_reply = std::max(max_reply, rsi[i].max_reply_us);
    late = std::max(late, rsi[i].late_seen);
    covered = std::max(covered, rsi[i].covered);
    send_errors = std::max(send_errors, rsi[i].send_errors);
    if (i > 0 && rsi[i - 1].link_up && !rsi[i].link_up) ++link_drops;
  }
  return {{"messages", counts},
          {"undecodable", undecodable},
          {"picks", rows},
          {"summary",
           {{"attempted", picks.size()},
            {"succeeded", ok},
            {"success_rate", picks.empty() ? 0.0 : static_cast<double>(ok) / static_cast<double>(picks.size())},
            {"pick_s_median", median(pick_s)},
            {"cycle_s_median", median(cycle_s)},
            {"rsi_max_reply_us", max_reply},
            {"rsi_late_seen", late},
            {"rsi_link_drops", link_drops},
            {"rsi_covered", covered},
            {"rsi_send_errors", send_errors},
            {"final_state", state},
            {"events", events.size()}}}};
}

}  // namespace cell::monitor

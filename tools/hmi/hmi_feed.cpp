#include "hmi/hmi_feed.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <lcm/lcm-cpp.hpp>
#include <stdexcept>

#include "monitor/snapshot.h"

namespace cell::hmi {

int64_t wallMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

CellFeed::CellFeed(std::string name, std::string lcm_url, std::string prefix, std::string control_socket)
    : name_(std::move(name)), url_(std::move(lcm_url)), prefix_(std::move(prefix)), socket_(std::move(control_socket)), model_(prefix_) {
  model_.max_rsi = 600;  // ten minutes at the daemon's rate: the last minute's histogram needs one
}

CellFeed::~CellFeed() { stop(); }

void CellFeed::start() {
  lcm_ = std::make_unique<lcm::LCM>(url_);
  if (!lcm_->good()) throw std::runtime_error("cell '" + name_ + "': cannot open LCM at " + url_);
  lcm_->subscribeFunction(prefix_ + ".*",
                          +[](const lcm::ReceiveBuffer* rb, const std::string& ch, CellFeed* self) {
                            self->feed(ch, rb->data, static_cast<int>(rb->data_size), wallMs());
                          },
                          this);
  running_ = true;
  thread_ = std::thread([this] { run(); });
}

void CellFeed::stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
  lcm_.reset();
}

void CellFeed::run() {
  // A provider that has ended (a log read to its end) returns at once: wait instead of spinning.
  while (running_.load())
    if (lcm_->handleTimeout(100) < 0) std::this_thread::sleep_for(std::chrono::milliseconds(200));
}

void CellFeed::feed(const std::string& channel, const void* data, int size, int64_t wall_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  if (!model_.feed(channel, data, size)) return;
  ++messages_;
  last_rx_ms_ = wall_ms;
  const std::string type = channel.substr(prefix_.size());
  if (type == "STATE" && model_.state != last_state_) {
    transitions_.push_back({++seq_, model_.state, model_.previous, model_.why, wall_ms});
    if (transitions_.size() > 500) transitions_.pop_front();
    last_state_ = model_.state;
    state_seen_ms_ = wall_ms;
  }
  if (type == "VIEW") ++view_version_;
  if (type == "CLOUD" || type == "DETECTIONS" || type == "PICK") ++cloud_version_;
  if (type == "VIEW" || type == "DETECTIONS" || type == "PICK") ++view_version_;
  ++version_;
}

namespace {

/// The reply-time histogram over the last minute: the newest cumulative histogram less the one
/// about a minute older (the whole of it when the link restarted in between).
std::array<int64_t, 16> lastMinute(const std::vector<monitor::RsiSample>& rsi) {
  std::array<int64_t, 16> h{};
  if (rsi.empty()) return h;
  const auto& last = rsi.back();
  const monitor::RsiSample* old = nullptr;
  for (auto it = rsi.rbegin(); it != rsi.rend(); ++it)
    if (last.utime - it->utime >= 60'000'000) {
      old = &*it;
      break;
    }
  for (std::size_t i = 0; i < h.size(); ++i) {
    h[i] = last.hist[i];
    if (old && old->hist[i] <= last.hist[i]) h[i] -= old->hist[i];
  }
  return h;
}

}  // namespace

nlohmann::json CellFeed::payload(int64_t now_ms, uint64_t since_seq) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto& m = model_;
  int ok = 0, first = 0;
  for (const auto& p : m.picks) {
    ok += p.success ? 1 : 0;
    first += p.success && p.attempts == 1 ? 1 : 0;
  }
  nlohmann::json j = {{"name", name_},
                      {"messages", messages_},
                      {"state", m.state},
                      {"previous", m.previous},
                      {"why", m.why},
                      {"time_in_state_s", state_seen_ms_ > 0 ? static_cast<double>(now_ms - state_seen_ms_) * 1e-3 : 0.0},
                      {"picked", m.picked},
                      {"objects", m.objects},
                      {"picks_seen", m.picks.size()},
                      {"picks_ok", ok},
                      {"failed_picks", static_cast<int>(m.picks.size()) - ok},
                      {"first_attempt_success", first},
                      {"first_attempt_rate", m.picks.empty() ? 0.0 : static_cast<double>(first) / static_cast<double>(m.picks.size())},
                      {"picks_per_hour", m.picksPerHour()},
                      {"view_version", view_version_},
                      {"cloud_version", cloud_version_},
                      {"has_view", m.view.width > 0},
                      {"has_cloud", !m.cloud.x.empty()},
                      {"rx_wall_ms", last_rx_ms_},
                      {"silent_s", last_rx_ms_ > 0 ? static_cast<double>(now_ms - last_rx_ms_) * 1e-3 : -1.0}};
  nlohmann::json tr = nlohmann::json::array();
  for (const auto& t : transitions_)
    if (t.seq > since_seq) tr.push_back({{"seq", t.seq}, {"state", t.state}, {"previous", t.previous}, {"why", t.why}, {"wall_ms", t.wall_ms}});
  j["transitions"] = tr;
  j["transition_seq"] = seq_;
  if (!m.rsi.empty()) {
    const auto& r = m.rsi.back();
    j["rsi"] = {{"link_up", r.link_up},         {"packets", r.packets},         {"answered", r.answered},
                {"late", r.late_seen},          {"parse_errors", r.parse_errors}, {"link_losses", r.link_losses},
                {"max_reply_us", r.max_reply_us}, {"p99_reply_us", r.p99_reply_us}, {"hist_last_minute", lastMinute(m.rsi)}};
  }
  nlohmann::json dets = nlohmann::json::array();
  for (const auto& d : m.detections)
    dets.push_back({{"kind", d.kind}, {"graspable", d.graspable}, {"refusal", d.refusal}, {"radius_mm", d.radius_m * 1e3},
                    {"centroid_m", d.centroid}});
  j["detections"] = dets;
  nlohmann::json ev = nlohmann::json::array();
  for (std::size_t i = m.events.size() > 30 ? m.events.size() - 30 : 0; i < m.events.size(); ++i)
    ev.push_back({{"level", m.events[i].level}, {"text", m.events[i].text}, {"utime", m.events[i].utime}});
  j["events"] = ev;
  nlohmann::json picks = nlohmann::json::array(), cycle = nlohmann::json::array();
  for (std::size_t i = m.picks.size() > 20 ? m.picks.size() - 20 : 0; i < m.picks.size(); ++i) {
    const auto& p = m.picks[i];
    picks.push_back({{"n", i + 1}, {"success", p.success}, {"kind", p.kind}, {"attempts", p.attempts}, {"pick_s", p.pick_s},
                     {"radius_mm", p.radius_m * 1e3}});
  }
  // Cycle time per pick: between successive successful picks, by the daemon's stamps.
  int64_t prev = 0;
  for (const auto& p : m.picks) {
    if (!p.success) continue;
    if (prev) cycle.push_back(static_cast<double>(p.utime - prev) * 1e-6);
    prev = p.utime;
  }
  if (cycle.size() > 200) cycle.erase(cycle.begin(), cycle.begin() + static_cast<std::ptrdiff_t>(cycle.size() - 200));
  j["last_picks"] = picks;
  j["cycle_s"] = cycle;
  return j;
}

bool CellFeed::picture(const std::string& which, std::vector<uint8_t>& image) const {
  if (which != "camera" && which != "top") return false;
  std::lock_guard<std::mutex> lock(mu_);
  // Each picture is drawn once per change of what it shows, and only when asked for.
  const uint64_t v = which == "camera" ? view_version_ : cloud_version_;
  Drawn& d = drawn_[which];
  if (d.version != v) {
    d.version = v;
    d.image.clear();
    std::map<std::string, std::vector<uint8_t>> out;
    try {
      monitor::renderSnapshot(model_, out, 640, 480, 0.95, 10.0, nullptr, which, true);
    } catch (const std::exception&) {
      // nothing to draw yet
    }
    if (out.count(which)) d.image = std::move(out[which]);
  }
  if (d.image.empty()) return false;
  image = d.image;
  return true;
}

}  // namespace cell::hmi

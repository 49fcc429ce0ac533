#include "controller/telemetry_observer.h"

#include <bincell/cell_state_t.hpp>
#include <bincell/detections_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>

namespace cell {
namespace {
int64_t utime() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
void copy3(double* dst, const Eigen::Vector3d& v) {
  dst[0] = v.x();
  dst[1] = v.y();
  dst[2] = v.z();
}
}  // namespace

CellObserver telemetryObserver(Telemetry& tm, int objects, CellObserver next) {
  auto picked = std::make_shared<int>(0);
  CellObserver o;
  o.on_transition = [&tm, objects, picked, next](State from, State to, const std::string& why) {
    bincell::cell_state_t m;
    m.utime = utime();
    m.state = toString(to);
    m.previous = toString(from);
    m.why = why;
    m.picked = *picked;
    m.objects = objects;
    tm.publishMsg("STATE", m);
    if (next.on_transition) next.on_transition(from, to, why);
  };
  o.on_pick = [&tm, picked, next](const std::string& line, bool ok) {
    const auto j = nlohmann::json::parse(line);
    bincell::pick_result_t m;
    m.utime = utime();
    m.success = ok;
    m.kind = j.value("kind", "");
    for (int i = 0; i < 3; ++i) {
      m.centroid_m[i] = j["centroid_m"][static_cast<std::size_t>(i)];
      m.normal[i] = j["approach_normal"][static_cast<std::size_t>(i)];
    }
    m.radius_m = j.value("radius_m", 0.0);
    m.attempts = j.value("attempts", 1);
    m.pick_s = j.value("pick_s", 0.0);
    if (ok) ++*picked;
    tm.publishMsg("PICK", m);
    if (next.on_pick) next.on_pick(line, ok);
  };
  o.on_perception = [&tm, next](const perception::PerceptionOutput& out) {
    bincell::detections_t m;
    m.utime = utime();
    for (const auto& d : out.detections) {
      bincell::detection_t x;
      x.kind = d.kind;
      copy3(x.centroid_m, d.centroid);
      copy3(x.axis, d.axis);
      copy3(x.normal, d.approach_normal);
      x.radius_m = d.radius_m;
      x.length_m = d.length_m;
      x.graspable = d.graspable;
      m.items.push_back(x);
    }
    m.n = static_cast<int32_t>(m.items.size());
    for (const auto& [stage, ms] : out.timings_ms) {
      m.stage.push_back(stage);
      m.stage_ms.push_back(ms);
    }
    m.stages = static_cast<int32_t>(m.stage.size());
    tm.publishMsg("DETECTIONS", m);
    if (next.on_perception) next.on_perception(out);
  };
  return o;
}

void publishRsiHealth(Telemetry& tm, const rsi::RsiEndpoint& ep) {
  const auto h = ep.health();
  bincell::rsi_health_t m;
  m.utime = utime();
  m.link_up = ep.state().link_up;
  m.packets = static_cast<int64_t>(h.packets);
  m.answered = static_cast<int64_t>(h.answered);
  m.parse_errors = static_cast<int64_t>(h.parse_errors);
  m.late_seen = static_cast<int64_t>(h.late_seen);
  m.dropped_foreign = static_cast<int64_t>(h.dropped_foreign);
  m.stale_skipped = static_cast<int64_t>(h.stale_skipped);
  m.max_reply_us = static_cast<double>(h.max_reply_ns) * 1e-3;
  for (int i = 0; i < 16; ++i) m.reply_hist[i] = static_cast<int64_t>(h.reply_hist[static_cast<std::size_t>(i)]);
  tm.publishMsg("RSI", m);
}

}  // namespace cell

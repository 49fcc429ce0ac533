#include "controller/telemetry_observer.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/sinks/base_sink.h>
#include <spdlog/spdlog.h>

#include <bincell/cell_state_t.hpp>
#include <bincell/cloud_t.hpp>
#include <bincell/detections_t.hpp>
#include <bincell/event_t.hpp>
#include <bincell/view_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <algorithm>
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

void publishState(Telemetry& tm, const std::string& state, const std::string& previous, const std::string& why, int picked,
                  int objects) {
  bincell::cell_state_t m;
  m.utime = utime();
  m.state = state;
  m.previous = previous;
  m.why = why;
  m.picked = picked;
  m.objects = objects;
  tm.publishMsg("STATE", m);
}

CellObserver telemetryObserver(Telemetry& tm, int objects, CellObserver next, const CameraIntrinsics& camera) {
  auto picked = std::make_shared<int>(0);
  CellObserver o;
  o.on_transition = [&tm, objects, picked, next](State from, State to, const std::string& why) {
    publishState(tm, toString(to), toString(from), why, *picked, objects);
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
      x.kind = toString(d.kind);
      copy3(x.centroid_m, d.centroid);
      copy3(x.axis, d.axis);
      copy3(x.normal, d.approach_normal);
      x.radius_m = d.radius_m;
      x.length_m = d.length_m;
      x.length_seen_m = d.length_seen_m;
      x.pieces = d.pieces;
      x.circle_from = perception::circleFrom(d);
      x.graspable = d.graspable;
      x.refusal = d.refusal ? d.refusal : "";
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k) x.centroid_cov[r * 3 + k] = d.has_uncertainty ? d.centroid_cov(r, k) : 0.0;
      m.items.push_back(x);
    }
    m.n = static_cast<int32_t>(m.items.size());
    for (const auto& [stage, ms] : out.timings_ms) {
      m.stage.push_back(stage);
      m.stage_ms.push_back(ms);
    }
    m.stages = static_cast<int32_t>(m.stage.size());
    m.scale_mode = out.scale.automatic ? "auto" : "fixed";
    m.spacing_m = out.scale.spacing_m;
    m.noise_m = out.scale.noise_m;
    m.voxel_m = out.scale.voxel_m;
    m.normal_radius_m = out.scale.normal_radius_m;
    m.inlier_m = out.scale.inlier_m;
    tm.publishMsg("DETECTIONS", m);
    // The cloud with region labels, subsampled evenly.
    bincell::cloud_t c;
    c.utime = m.utime;
    const std::size_t total = out.cloud.size();
    const std::size_t cap = static_cast<std::size_t>(tm.config().cloud_max_points);
    const std::size_t step = std::max<std::size_t>(1, (total + cap - 1) / cap);
    std::vector<int16_t> label(total, -1);
    for (std::size_t r = 0; r < out.patches.size(); ++r)
      for (int i : out.patches[r]) label[static_cast<std::size_t>(i)] = static_cast<int16_t>(std::min<std::size_t>(r, 32767));
    for (std::size_t i = 0; i < total; i += step) {
      c.x.push_back(out.cloud.xyz[i].x());
      c.y.push_back(out.cloud.xyz[i].y());
      c.z.push_back(out.cloud.xyz[i].z());
      c.label.push_back(label[i]);
    }
    c.n = static_cast<int32_t>(c.x.size());
    c.total = static_cast<int32_t>(total);
    tm.publishMsg("CLOUD", c);
    if (next.on_perception) next.on_perception(out);
  };
  o.on_view = [&tm, camera, next](const Image& img, const Pose& T_B_C) {
    const int s = tm.config().view_scale;
    bincell::view_t v;
    v.utime = utime();
    v.scale = s;
    v.width = img.width / s;
    v.height = img.height / s;
    v.fx = camera.fx / s;
    v.fy = camera.fy / s;
    v.cx = (camera.cx + 0.5) / s - 0.5;
    v.cy = (camera.cy + 0.5) / s - 0.5;
    const double dist[5] = {camera.k1, camera.k2, camera.p1, camera.p2, camera.k3};
    std::copy(dist, dist + 5, v.dist);
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) v.T_B_C[r * 4 + k] = T_B_C.matrix()(r, k);
    // Area-averaged, then JPEG: a raw view would be too large to cross a multicast bus intact.
    const cv::Mat full(img.height, img.width, CV_8UC1, const_cast<uint8_t*>(img.data.data()));
    cv::Mat small;
    cv::resize(full, small, cv::Size(v.width, v.height), 0, 0, cv::INTER_AREA);
    cv::imencode(".jpg", small, v.data, {cv::IMWRITE_JPEG_QUALITY, 90});
    v.encoding = "jpeg";
    v.n = static_cast<int32_t>(v.data.size());
    tm.publishMsg("VIEW", v);
    if (next.on_view) next.on_view(img, T_B_C);
  };
  return o;
}

namespace {
class EventSink : public spdlog::sinks::base_sink<std::mutex> {
 public:
  explicit EventSink(Telemetry& tm) : tm_(tm) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    if (msg.level < spdlog::level::warn) return;
    bincell::event_t e;
    e.utime = utime();
    e.level = msg.level >= spdlog::level::err ? "error" : "warning";
    e.text.assign(msg.payload.data(), msg.payload.size());
    tm_.publishMsg("EVENT", e);
  }
  void flush_() override {}

 private:
  Telemetry& tm_;
};
}  // namespace

std::shared_ptr<void> forwardLogEvents(Telemetry& tm) {
  auto logger = spdlog::default_logger();
  auto sink = std::make_shared<EventSink>(tm);
  logger->sinks().push_back(sink);
  // The guard takes the sink out again (before the telemetry it points to is gone).
  return std::shared_ptr<void>(nullptr, [logger, sink](void*) {
    auto& sinks = logger->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink), sinks.end());
  });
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
  m.standby_answered = static_cast<int64_t>(h.standby_answered);
  m.covered = static_cast<int64_t>(h.covered);
  m.duplicates = static_cast<int64_t>(h.duplicates);
  m.ipoc_gaps = static_cast<int64_t>(h.ipoc_gaps);
  m.link_losses = static_cast<int64_t>(h.link_losses);
  m.send_errors = static_cast<int64_t>(h.send_errors);
  m.max_reply_us = static_cast<double>(h.max_reply_ns) * 1e-3;
  for (int i = 0; i < 16; ++i) m.reply_hist[i] = static_cast<int64_t>(h.reply_hist[static_cast<std::size_t>(i)]);
  tm.publishMsg("RSI", m);
}

}  // namespace cell

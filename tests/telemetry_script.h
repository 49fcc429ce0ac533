#pragma once
// A scripted telemetry session for the monitoring tests: every message type once or more,
// encoded as the controller publishes them, in the order a short run produces them.
#include <bincell/cell_state_t.hpp>
#include <bincell/cloud_t.hpp>
#include <bincell/detections_t.hpp>
#include <bincell/event_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <bincell/view_t.hpp>
#include <array>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <utility>
#include <vector>

namespace cell::test {

inline const std::array<double, 3> kPickedAt{0.6, 0.05, 0.0};
inline const std::array<double, 3> kFailedAt{0.4, -0.1, 0.0};
inline const std::array<double, 3> kPendingAt{0.5, 0.1, 0.02};

template <class Msg>
std::vector<uint8_t> enc(const Msg& m) {
  std::vector<uint8_t> b(static_cast<std::size_t>(m.getEncodedSize()));
  m.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

inline bincell::view_t scriptedView(bool jpeg) {
  bincell::view_t v{};
  v.utime = 5'000'000;
  v.width = 640;
  v.height = 480;
  v.scale = 4;
  v.fx = v.fy = 300;
  v.cx = 319.5;
  v.cy = 239.5;
  // Looking straight down from (0.5, 0, 1): camera x = B x, y = -B y, z = -B z.
  const double T[16] = {1, 0, 0, 0.5, 0, -1, 0, 0, 0, 0, -1, 1.0, 0, 0, 0, 1};
  std::copy(T, T + 16, v.T_B_C);
  std::vector<uint8_t> grey(640 * 480, 100);
  if (jpeg) {
    cv::imencode(".jpg", cv::Mat(480, 640, CV_8UC1, grey.data()), v.data);
    v.encoding = "jpeg";
  } else {
    v.data = grey;
    v.encoding = "raw";
  }
  v.n = static_cast<int32_t>(v.data.size());
  return v;
}

inline std::vector<std::pair<std::string, std::vector<uint8_t>>> scriptedTelemetry() {
  std::vector<std::pair<std::string, std::vector<uint8_t>>> out;
  auto state = [&](int64_t t, const char* from, const char* to, int picked) {
    bincell::cell_state_t s{};
    s.utime = t;
    s.previous = from;
    s.state = to;
    s.why = "";
    s.picked = picked;
    s.objects = 3;
    out.emplace_back("BINCELL_STATE", enc(s));
  };
  auto rsi = [&](int64_t t, bool up, int64_t late) {
    bincell::rsi_health_t r{};
    r.utime = t;
    r.link_up = up;
    r.packets = r.answered = 1000 + t / 1000;
    r.late_seen = late;
    r.standby_answered = 40 + t / 1'000'000;
    r.covered = t / 1'000'000;  // grows with the run: the summary keeps the newest
    r.max_reply_us = 412.5;
    r.reply_hist[5] = 900;  // [32, 64) us
    r.reply_hist[7] = 99;   // [128, 256) us: the p99 bin
    r.reply_hist[8] = 1;
    out.emplace_back("BINCELL_RSI", enc(r));
  };
  auto pick = [&](int64_t t, bool ok, const std::array<double, 3>& c, int attempts) {
    bincell::pick_result_t p{};
    p.utime = t;
    p.success = ok;
    p.kind = "cylinder";
    std::copy(c.begin(), c.end(), p.centroid_m);
    p.normal[2] = -1;
    p.radius_m = 0.021;
    p.attempts = attempts;
    p.pick_s = 4.5;
    out.emplace_back("BINCELL_PICK", enc(p));
  };
  state(1'000'000, "Init", "WaitRobot", 0);
  rsi(1'500'000, true, 0);
  state(2'000'000, "WaitRobot", "Scan", 0);
  bincell::detections_t d{};
  d.utime = 3'000'000;
  for (int i = 0; i < 2; ++i) {
    bincell::detection_t x{};
    x.kind = i ? "top_face" : "cylinder";
    const auto& c = i ? kPendingAt : kPickedAt;
    std::copy(c.begin(), c.end(), x.centroid_m);
    x.normal[2] = -1;
    x.radius_m = 0.02;
    x.graspable = true;
    if (i == 1) {  // the pending one carries a covariance: sd 2, 2, 1 mm
      x.centroid_cov[0] = 4e-6;
      x.centroid_cov[4] = 4e-6;
      x.centroid_cov[8] = 1e-6;
    }
    d.items.push_back(x);
  }
  d.n = 2;
  d.stage = {"crop", "fit"};
  d.stage_ms = {10.0, 11.5};
  d.stages = 2;
  out.emplace_back("BINCELL_DETECTIONS", enc(d));
  bincell::cloud_t c{};
  c.utime = 3'000'000;
  for (int i = 0; i < 400; ++i) {
    c.x.push_back(static_cast<float>(0.4 + 0.001 * (i % 20) * 10));
    c.y.push_back(static_cast<float>(-0.1 + 0.01 * (i / 20)));
    c.z.push_back(0.02f);
    c.label.push_back(static_cast<int16_t>(i < 200 ? 0 : -1));
  }
  c.n = 400;
  c.total = 4000;
  out.emplace_back("BINCELL_CLOUD", enc(c));
  out.emplace_back("BINCELL_VIEW", enc(scriptedView(true)));
  pick(10'000'000, true, kPickedAt, 1);
  rsi(11'000'000, false, 3);  // a link drop
  pick(14'000'000, false, kFailedAt, 3);
  bincell::event_t e{};
  e.utime = 15'000'000;
  e.level = "warning";
  e.text = "cell: camera grab failed: timeout";
  out.emplace_back("BINCELL_EVENT", enc(e));
  rsi(16'000'000, true, 3);
  pick(18'000'000, true, {0.7, -0.05, 0.0}, 2);
  out.emplace_back("BINCELL_VIEW", enc(scriptedView(false)));
  state(20'000'000, "Check", "Done", 2);
  return out;
}

}  // namespace cell::test

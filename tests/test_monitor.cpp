// The monitoring tools: every telemetry type through an LCM log written here and read by
// cell-replay; snapshot pictures with the marks at the pixels the camera model predicts; the
// telemetry model fed over memq by a scripted publisher in this process.
#include <catch2/catch.hpp>
#include <bincell/cell_state_t.hpp>
#include <bincell/cloud_t.hpp>
#include <bincell/detections_t.hpp>
#include <bincell/event_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <bincell/view_t.hpp>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>

#include "monitor/dashboard.h"
#include "monitor/snapshot.h"
#include "monitor/telemetry_model.h"
#include "telemetry_script.h"

using namespace cell;
using namespace cell::test;

namespace {
std::string slurp(const std::string& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
int run(const std::string& cmd) { return WEXITSTATUS(std::system((cmd + " >/dev/null 2>&1").c_str())); }
const std::string kBin = BINCELL_BIN_DIR;
}  // namespace

TEST_CASE("Every telemetry type round-trips through an LCM log read by cell-replay") {
  const std::string log = "/tmp/bincell_replay_" + std::to_string(::getpid()) + ".lcm";
  {
    lcm::LogFile f(log, "w");
    REQUIRE(f.good());
    int64_t t = 1'000'000;
    auto put = [&](const std::string& ch, const std::vector<uint8_t>& bytes) {
      lcm::LogEvent e;
      e.eventnum = 0;
      e.timestamp = t;
      e.channel = ch;
      e.datalen = static_cast<int32_t>(bytes.size());
      e.data = const_cast<uint8_t*>(bytes.data());
      f.writeEvent(&e);
      t += 1000;
    };
    for (const auto& [ch, bytes] : scriptedTelemetry()) put(ch, bytes);
    put("LCM_SELF_TEST", {1, 2, 3});  // not ours: skipped and counted
  }
  const std::string out = log + ".json", plots = log + "_plots";
  REQUIRE(run(kBin + "/cell-replay " + log + " --json " + out + " --plots " + plots) == 0);
  const auto j = nlohmann::json::parse(slurp(out));
  for (const char* type : {"STATE", "PICK", "DETECTIONS", "RSI", "VIEW", "CLOUD", "EVENT"}) CHECK(j["messages"][type].get<int>() >= 1);
  CHECK(j["messages"]["PICK"] == 3);
  CHECK(j["messages"]["VIEW"] == 2);  // one JPEG, one raw
  CHECK(j["undecodable"] == 0);
  CHECK(j["log"]["other_channels"] == 1);
  REQUIRE(j["picks"].size() == 3);
  CHECK(j["picks"][0]["kind"] == "cylinder");
  CHECK(j["picks"][0]["radius_m"].get<double>() == Approx(0.021));
  CHECK(j["picks"][1]["success"] == false);
  CHECK(j["picks"][2]["attempts"] == 2);
  const auto& s = j["summary"];
  CHECK(s["succeeded"] == 2);
  CHECK(s["success_rate"].get<double>() == Approx(2.0 / 3.0));
  CHECK(s["rsi_max_reply_us"].get<double>() == Approx(412.5));  // a double: the coder must keep it
  CHECK(s["rsi_late_seen"] == 3);
  CHECK(s["rsi_link_drops"] == 1);
  CHECK(s["rsi_covered"] == 16);
  CHECK(s["final_state"] == "Done");
  CHECK(s["cycle_s_median"].get<double>() == Approx(8.0));
  CHECK(s["events"].get<int>() >= 2);  // the EVENT message and the failed pick
  for (const char* png : {"cycle_time_hist.png", "pick_success.png", "rsi_latency.png"}) {
    const cv::Mat img = cv::imread(plots + "/" + png);
    CHECK_FALSE(img.empty());
  }
  // A missing file is a clear error.
  CHECK(run(kBin + "/cell-replay /tmp/bincell_no_such_log.lcm") == 2);
  // A log cut mid-event (the logger killed): read up to its last whole event, with a warning.
  const std::string cut = log + ".cut";
  {
    const std::string bytes = slurp(log);
    std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() - 2);
  }
  const std::string cut_out = cut + ".json";
  REQUIRE(run(kBin + "/cell-replay " + cut + " --json " + cut_out) == 0);
  const auto jc = nlohmann::json::parse(slurp(cut_out));
  CHECK(jc["log"]["events"].get<int>() == j["log"]["events"].get<int>() - 1);
  const int warned = std::system((kBin + "/cell-replay " + cut + " 2>&1 >/dev/null | grep -q 'the log is cut after'").c_str());
  CHECK(WEXITSTATUS(warned) == 0);
  // Not a log at all, or a log with nothing of ours: exit 2, not "0 of 0 picks".
  std::ofstream(log + ".txt") << "this is not an LCM log\n";
  CHECK(run(kBin + "/cell-replay " + log + ".txt") == 2);
  {
    lcm::LogFile f(log + ".foreign", "w");
    lcm::LogEvent e;
    e.eventnum = 0;
    e.timestamp = 1;
    e.channel = "OTHER_APP";
    uint8_t b[3] = {1, 2, 3};
    e.datalen = 3;
    e.data = b;
    f.writeEvent(&e);
  }
  CHECK(run(kBin + "/cell-replay " + log + ".foreign") == 2);
}

TEST_CASE("Snapshot pictures: the marks sit at the pixels the camera model predicts") {
  monitor::TelemetryModel m;
  for (const auto& [ch, bytes] : scriptedTelemetry()) REQUIRE(m.feed(ch, bytes.data(), static_cast<int>(bytes.size())));
  REQUIRE(m.view.width == 640);  // the raw view came last
  const std::string dir = "/tmp/bincell_snapshot_" + std::to_string(::getpid());
  const auto info = monitor::writeSnapshot(m, dir);
  const cv::Mat cam = cv::imread(dir + "/camera.png");
  REQUIRE_FALSE(cam.empty());
  CHECK(cam.cols == 640);
  CHECK(cam.rows == 480);
  CHECK(info["camera"]["picked_marks"] == 2);
  CHECK(info["camera"]["failed_marks"] == 1);
  // The camera looks straight down from 1 m at (0.5, 0, 1) with f = 300 px: a point at
  // (0.6, 0.05, 0) lands at u = 319.5 + 30, v = 239.5 - 15.
  double u = 0, v = 0;
  REQUIRE(monitor::projectToView(m.view, kPickedAt, u, v));
  CHECK(u == Approx(349.5));
  CHECK(v == Approx(224.5));
  auto px = [&](int x, int y) { return cam.at<cv::Vec3b>(y, x); };
  const auto green = px(350, 225);
  CHECK(green == cv::Vec3b(monitor::MarkColors::kPicked[0], monitor::MarkColors::kPicked[1], monitor::MarkColors::kPicked[2]));
  // The failed pick: the centre of its X.
  REQUIRE(monitor::projectToView(m.view, kFailedAt, u, v));
  const auto red = px(static_cast<int>(std::lround(u)), static_cast<int>(std::lround(v)));
  CHECK(red == cv::Vec3b(monitor::MarkColors::kFailed[0], monitor::MarkColors::kFailed[1], monitor::MarkColors::kFailed[2]));
  // The pending graspable detection: a ring of radius 9, hollow in the middle.
  REQUIRE(monitor::projectToView(m.view, kPendingAt, u, v));
  const int cu = static_cast<int>(std::lround(u)), cv_ = static_cast<int>(std::lround(v));
  CHECK(px(cu + 9, cv_) == cv::Vec3b(monitor::MarkColors::kPending[0], monitor::MarkColors::kPending[1], monitor::MarkColors::kPending[2]));
  CHECK(px(cu, cv_) == cv::Vec3b(100, 100, 100));  // the view's own grey
  // Its 95 % ellipsoid, drawn 10x: semi-axis 2 mm * sqrt(7.81) * 10 = 56 mm, seen from 0.98 m
  // with f = 300 px: the outline crosses the row about 17 px to the right.
  CHECK(info["camera"]["ellipses"] == 1);
  const cv::Vec3b magenta(monitor::MarkColors::kEllipse[0], monitor::MarkColors::kEllipse[1], monitor::MarkColors::kEllipse[2]);
  int hit = -1;
  for (int x = cu + 12; x <= cu + 22 && hit < 0; ++x)
    if (px(x, cv_) == magenta) hit = x - cu;
  CHECK(hit >= 16);
  CHECK(hit <= 18);
  const cv::Mat top = cv::imread(dir + "/top.png");
  REQUIRE_FALSE(top.empty());
  CHECK(top.cols == 800);
  CHECK(top.rows == 600);
  CHECK(info["top"]["points"] == 400);
  // Region 0 is drawn in the first palette colour somewhere, unlabelled points in grey.
  CHECK(cv::countNonZero(cv::Mat(top == cv::Scalar(230, 120, 40)).reshape(1)) > 0);
  // Turned as the camera sees it: this camera has B x to the right and B y up in its image.
  CHECK(info["top"]["image_of_x"][0].get<double>() == Approx(1.0));
  CHECK(info["top"]["image_of_y"][1].get<double>() == Approx(-1.0));
  // With the bin: its outline is drawn, inside the picture, and the scale bar is round.
  BinGeometry bin;
  bin.T_B_bin.xyz_m = {0.5, 0.0, 0.0};
  const auto with_bin = monitor::writeSnapshot(m, dir + "_bin", 800, 600, 0.95, 10.0, &bin);
  CHECK(with_bin["top"]["bin_outline"] == true);
  const cv::Mat tb = cv::imread(dir + "_bin/top.png");
  REQUIRE_FALSE(tb.empty());
  // The outer outline's light grey runs along a whole edge of the bin: many pixels of it.
  CHECK(cv::countNonZero(cv::Mat(tb == cv::Scalar(200, 200, 200)).reshape(1)) > 3 * 200);
  const double bar = with_bin["top"]["scale_bar_m"];
  CHECK((bar == 0.05 || bar == 0.1 || bar == 0.2));
  CHECK(bar * with_bin["top"]["px_per_m"].get<double>() <= 800 / 5.0);
}

TEST_CASE("Telemetry model over memq: a full status set from a scripted publisher") {
  lcm::LCM bus("memq://");
  REQUIRE(bus.good());
  monitor::TelemetryModel m;
  bus.subscribeFunction("BINCELL_.*",
                        +[](const lcm::ReceiveBuffer* rb, const std::string& ch, monitor::TelemetryModel* mm) { mm->feed(ch, rb->data, static_cast<int>(rb->data_size)); },
                        &m);
  CHECK_FALSE(m.fullStatus());
  for (const auto& [ch, bytes] : scriptedTelemetry()) {
    bus.publish(ch, bytes.data(), static_cast<unsigned>(bytes.size()));
    bus.handleTimeout(50);
  }
  while (bus.handleTimeout(10) > 0) {
  }
  REQUIRE(m.fullStatus());
  const auto j = m.statusJson();
  CHECK(j["state"] == "Done");
  CHECK(j["picked"] == 2);
  CHECK(j["detections"].size() == 2);
  CHECK(j["rsi"]["link_up"] == true);
  CHECK(j["rsi"]["p99_reply_us"].get<double>() == 256.0);
  CHECK(j["rsi"]["covered"] == 16);  // the newest health message's counters
  CHECK(j["rsi"]["standby_answered"] == 56);
  CHECK(j["stage_ms"]["fit"].get<double>() == Approx(11.5));
  CHECK(j["last_events"].size() >= 2);
  // A message that does not decode is counted, not trusted.
  const uint8_t junk[5] = {1, 2, 3, 4, 5};
  CHECK_FALSE(m.feed("BINCELL_PICK", junk, 5));
  CHECK(m.undecodable == 1);
}

TEST_CASE("Monitor over memq: live, then silent - the dashboard says since when, the link is 'last seen', the last pick shown") {
  lcm::LCM bus("memq://");
  REQUIRE(bus.good());
  struct Fed {
    monitor::TelemetryModel m;
    int64_t rx_ns = 0;  // the monitor's clock, set by the test
  } fed;
  bus.subscribeFunction("BINCELL_.*",
                        +[](const lcm::ReceiveBuffer* rb, const std::string& ch, Fed* f) {
                          f->m.feed(ch, rb->data, static_cast<int>(rb->data_size), f->rx_ns);
                        },
                        &fed);
  const int64_t t0 = 1'000'000'000'000;
  auto text = [](const std::vector<monitor::DashLine>& lines) {
    std::string s;
    for (const auto& l : lines) s += l.text + "\n";
    return s;
  };
  // Before any message: waiting, not "up".
  CHECK_THAT(text(monitor::dashboard(fed.m, "memq://", t0, 0, 3.0, false)), Catch::Contains("waiting for telemetry"));
  int i = 0;
  for (const auto& [ch, bytes] : scriptedTelemetry()) {
    fed.rx_ns = t0 + (++i) * 10'000'000;  // one message every 10 ms
    bus.publish(ch, bytes.data(), static_cast<unsigned>(bytes.size()));
    bus.handleTimeout(50);
  }
  while (bus.handleTimeout(10) > 0) {
  }
  const int64_t last = fed.rx_ns;
  REQUIRE(fed.m.last_rx_ns == last);
  // Live: no alarm, the link UP, the last pick and the rates shown.
  const auto live = monitor::dashboard(fed.m, "memq://", last + 500'000'000, 0, 3.0, false);
  const std::string l = text(live);
  CHECK_THAT(l, !Catch::Contains("NO TELEMETRY"));
  CHECK_THAT(l, Catch::Contains("RSI link UP"));
  CHECK_THAT(l, Catch::Contains("last pick:"));
  CHECK_THAT(l, Catch::Contains("picks/h"));
  CHECK_THAT(l, Catch::Contains("perception:  "));
  CHECK_THAT(l, !Catch::Contains("ms ms"));
  CHECK(fed.m.statusJson(last + 500'000'000)["telemetry_silent_s"].get<double>() == Approx(0.5));
  // Silent for 10 s (the daemon exited): the alarm line first, the link as last seen.
  const std::time_t wall = 1'700'000'000;
  const auto silent = monitor::dashboard(fed.m, "memq://", last + 10'000'000'000, wall, 3.0, false);
  REQUIRE(silent.size() > 2);
  CHECK(silent[1].style == monitor::DashLine::Alarm);
  CHECK_THAT(silent[1].text, Catch::Contains("NO TELEMETRY since") && Catch::Contains("(10 s)"));
  const std::string s = text(silent);
  CHECK_THAT(s, Catch::Contains("RSI link last seen up"));
  CHECK_THAT(s, !Catch::Contains("RSI link UP"));
  // The state repeated by the daemon does not restart its clock nor repeat a fault event.
  bincell::cell_state_t st{};
  st.utime = 9'000'000;
  st.state = fed.m.state;
  st.why = fed.m.why;
  const int64_t since = fed.m.state_since_utime;
  const std::size_t events = fed.m.events.size();
  const auto b = enc(st);
  fed.rx_ns = last + 11'000'000'000;
  bus.publish("BINCELL_STATE", b.data(), static_cast<unsigned>(b.size()));
  bus.handleTimeout(50);
  CHECK(fed.m.state_since_utime == since);
  CHECK(fed.m.events.size() == events);
  CHECK_THAT(text(monitor::dashboard(fed.m, "memq://", fed.rx_ns + 1'000'000'000, wall, 3.0, false)), !Catch::Contains("NO TELEMETRY"));
}

// The real drivers against Aravis's own GigE Vision fake camera, served from this process on
// 127.0.0.1 (no broadcast: the drivers open it by numeric IP), and the scanCONTROL profile
// decoder on buffers built here in every mode.
#include <arv.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

#include "drivers/aravis/aravis_camera.h"
#include "drivers/aravis/pixel_convert.h"
#include "drivers/aravis/scancontrol.h"
#include "drivers/aravis/scancontrol_profile.h"

using namespace cell;
using namespace cell::scancontrol;

namespace {

// Frame marker: bytes 0..3 the frame number (little endian), then (number + i) & 0xFF.
// The fake hands the pattern a buffer whose data size reads 0: the size is ours to know.
struct MarkerState {
  std::atomic<uint32_t> n{0};
  size_t size = 0;
};
void markerFill(ArvBuffer* b, void* data, guint32, guint32, ArvPixelFormat) {
  auto* st = static_cast<MarkerState*>(data);
  size_t unused = 0;
  auto* p = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(b, &unused)));
  const size_t size = st->size;
  const uint32_t n = st->n.fetch_add(1);
  for (size_t i = 4; i < size; i += 997) p[i] = static_cast<uint8_t>((n + i) & 0xFF);
  std::memcpy(p, &n, 4);
}

ArvGvFakeCamera* startFake(int width, int height, ArvFakeCameraFillPattern fill, void* data, double fps = 30) {
  ArvGvFakeCamera* gv = arv_gv_fake_camera_new("127.0.0.1", "BINCELL-TEST");
  REQUIRE(gv != nullptr);
  REQUIRE(arv_gv_fake_camera_is_running(gv));
  ArvFakeCamera* f = arv_gv_fake_camera_get_fake_camera(gv);
  arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_SENSOR_WIDTH, static_cast<guint32>(width));
  arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_SENSOR_HEIGHT, static_cast<guint32>(height));
  arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_WIDTH, static_cast<guint32>(width));
  arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_HEIGHT, static_cast<guint32>(height));
  arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US, static_cast<guint32>(1e6 / fps));
  arv_fake_camera_set_fill_pattern(f, fill, data);
  return gv;
}

CameraConfig fakeCameraConfig() {
  CameraConfig c;
  c.backend = CameraBackend::Aravis;
  c.address = "127.0.0.1";
  c.trigger = "free_run";
  c.exposure_us = 1000;
  c.buffers = 6;
  c.reconnect_min_ms = 50;
  c.reconnect_max_ms = 400;
  return c;
}

}  // namespace

TEST_CASE("Sensor time and exposure register encodings") {
  for (double s : {0.0, 0.000125, 1.5, 63.9999, 127.99}) CHECK(decodeTime(encodeTime(s)) == Approx(s).margin(1.0 / (8000.0 * 3072.0)));
  CHECK(decodeTime(encodeTime(130.25)) == Approx(2.25).margin(1e-6));  // 128 s period
  // 7 bits seconds | 13 bits 1/8000 s | 12 bits of 1/3072 of a cycle.
  CHECK(encodeTime(1.0) == (1u << 25));
  CHECK(encodeTime(1.0 / 8000.0) == (1u << 12));
  uint32_t reg = 0;
  REQUIRE(encodeExposureRegister(105, reg));
  CHECK(reg == ((5u << 12) | 10u));
  CHECK(decodeExposureRegister(reg) == 105.0);
  REQUIRE(encodeExposureRegister(40950, reg));
  CHECK(decodeExposureRegister(reg) == 40950.0);
  CHECK_FALSE(encodeExposureRegister(0.5, reg));
  CHECK_FALSE(encodeExposureRegister(40951, reg));
}

TEST_CASE("Profiles decode in full quarter pure and container layouts with the timestamp block") {
  const Scaling sc{0.002, 95.0};
  const int n = 64;
  std::vector<float> x(n), z(n);
  std::vector<uint16_t> inten(n);
  for (int i = 0; i < n; ++i) {
    x[static_cast<std::size_t>(i)] = static_cast<float>(-30.0 + i);
    z[static_cast<std::size_t>(i)] = static_cast<float>(100.0 + 0.5 * i);
    inten[static_cast<std::size_t>(i)] = static_cast<uint16_t>(100 + i);
  }
  x[7] = std::nanf("");  // no reflection
  const Stamp st{0xABCDEF, 12.5, 12.5001, 0xdead};
  for (Mode m : {Mode::Full, Mode::Quarter, Mode::Pure, Mode::Container}) {
    std::vector<uint8_t> buf(static_cast<std::size_t>(n * bytesPerPoint(m)));
    encodeProfile(x.data(), z.data(), inten.data(), n, m, sc, st, buf.data());
    Profile p;
    Stamp got;
    REQUIRE(decodeProfile(buf.data(), buf.size(), m, n, sc, p, got) == DriverStatus::Ok);
    CHECK(got.counter == 0xABCDEF);
    CHECK(p.counter == 0xABCDEF);
    CHECK(got.shutter_open_s == Approx(12.5).margin(1e-6));
    CHECK(got.shutter_close_s == Approx(12.5001).margin(1e-6));
    CHECK(got.word2 == 0xdead);
    // The timestamp overwrites the last 16 bytes: 4 points at 4 B, 1 point at 16 B, none of
    // the first reflection at 64 B.
    const int lost_tail = m == Mode::Full ? 0 : 16 / bytesPerPoint(m);
    int valid = 0;
    for (int i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (i == 7 || i >= n - lost_tail) {
        CHECK(p.valid[k] == 0);
        CHECK(std::isnan(p.z_m[k]));
        continue;
      }
      ++valid;
      CHECK(p.valid[k] == 1);
      CHECK(p.x_m[k] == Approx(x[k] * 1e-3).margin(1e-6));
      CHECK(p.z_m[k] == Approx(z[k] * 1e-3).margin(1e-6));
      if (m == Mode::Full || m == Mode::Quarter) CHECK(p.intensity[k] == inten[k]);
    }
    CHECK(valid == n - 1 - lost_tail);
  }
  // A buffer of the wrong size for the mode is corrupt, not read past its end.
  std::vector<uint8_t> small(100);
  Profile p;
  Stamp got;
  CHECK(decodeProfile(small.data(), small.size(), Mode::Quarter, n, sc, p, got) == DriverStatus::Corrupt);
}

TEST_CASE("Profile counter: lost profiles across the 24-bit wrap and duplicates") {
  CounterTracker t;
  CHECK(t.next(0xFFFFFD));
  CHECK(t.next(0xFFFFFE));
  CHECK(t.next(0x000001));  // 0xFFFFFF and 0 lost across the wrap
  CHECK(t.lost == 2);
  CHECK_FALSE(t.next(0x000001));
  CHECK(t.duplicates == 1);
  CHECK(t.next(0x000002));
  CHECK(t.lost == 2);
}

TEST_CASE("Clock mapping: the 128 s sensor clock unwraps and the smallest latency wins") {
  ClockMapper m(128'000'000'000);
  const int64_t host0 = 5'000'000'000'000;
  // Device 127.9 s, then 0.1 s after the wrap; latencies 3, 1, 2 ms.
  CHECK(m.map(127'900'000'000, host0 + 3'000'000) == host0 + 3'000'000);  // one sample: its own time
  // 0.2 s later on the device (across the wrap), received with 2 ms less latency.
  const int64_t a = m.map(100'000'000, host0 + 200'000'000 + 1'000'000);
  CHECK(a == host0 + 201'000'000);
  // A slower reception is mapped with the best offset seen: 1 ms before it arrived.
  const int64_t b = m.map(200'000'000, host0 + 300'000'000 + 2'000'000);
  CHECK(b == host0 + 301'000'000);
}

TEST_CASE("GigE fake camera at 2448x2048: frames arrive intact and in order over loopback") {
  MarkerState marker;
  marker.size = 2448u * 2048u;
  ArvGvFakeCamera* gv = startFake(2448, 2048, markerFill, &marker, 20);
  AravisCamera cam(fakeCameraConfig());
  REQUIRE(cam.open() == DriverStatus::Ok);
  CHECK(cam.width() == 2448);
  CHECK(cam.height() == 2048);
  CHECK(cam.pixelFormat() == "Mono8");
  REQUIRE(cam.start() == DriverStatus::Ok);
  Image img;
  uint32_t prev = 0;
  int got = 0, in_order = 0, intact = 0;
  int64_t prev_stamp = 0;
  bool stamps_rise = true;
  for (int i = 0; i < 40 && got < 20; ++i) {
    if (cam.grab(img, 2000) != DriverStatus::Ok) continue;
    uint32_t n = 0;
    std::memcpy(&n, img.data.data(), 4);
    if (got > 0 && n == prev + 1) ++in_order;
    bool ok = img.width == 2448 && img.height == 2048;
    for (size_t k = 4; k < img.data.size(); k += 997) ok = ok && img.data[k] == static_cast<uint8_t>((n + k) & 0xFF);
    intact += ok ? 1 : 0;
    if (got > 0 && img.stamp_ns <= prev_stamp) stamps_rise = false;
    prev_stamp = img.stamp_ns;
    prev = n;
    ++got;
  }
  REQUIRE(got == 20);
  CHECK(intact == 20);
  CHECK(in_order + static_cast<int>(cam.counters().dropped) >= 19);  // every gap is counted
  CHECK(stamps_rise);
  CHECK(cam.counters().frames == 20);
  cam.close();
  g_object_unref(gv);
}

TEST_CASE("GigE fake camera dies mid-stream: timeouts then Disconnected - a new camera is reconnected") {
  MarkerState marker;
  marker.size = 640u * 480u;
  ArvGvFakeCamera* gv = startFake(640, 480, markerFill, &marker, 50);
  AravisCamera cam(fakeCameraConfig());
  REQUIRE(cam.open() == DriverStatus::Ok);
  REQUIRE(cam.start() == DriverStatus::Ok);
  Image img;
  int ok = 0;
  // On a loaded machine the loopback stream loses packets and frames come out incomplete
  // (counted, not returned): how many tries it takes is the scheduler's, bounded in time.
  const auto t_first = std::chrono::steady_clock::now();
  for (int i = 0; i < 400 && ok < 5 && std::chrono::steady_clock::now() - t_first < std::chrono::seconds(30); ++i)
    ok += cam.grab(img, 1000) == DriverStatus::Ok ? 1 : 0;
  REQUIRE(ok == 5);
  g_object_unref(gv);  // the camera is gone
  bool disconnected = false;
  const auto t0 = std::chrono::steady_clock::now();
  int late_frames = 0;  // frames already queued in the pool may still come out
  while (!disconnected && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(20)) {
    const DriverStatus s = cam.grab(img, 200);
    late_frames += s == DriverStatus::Ok ? 1 : 0;
    disconnected = s == DriverStatus::Disconnected;
  }
  CHECK(late_frames <= 6);
  REQUIRE(disconnected);
  CHECK(cam.counters().timeouts > 0);
  CHECK_FALSE(cam.lastError().empty());
  // A camera answers again at the address: the driver reconnects by itself.
  gv = startFake(640, 480, markerFill, &marker, 50);
  ok = 0;
  const auto t1 = std::chrono::steady_clock::now();
  while (ok < 3 && std::chrono::steady_clock::now() - t1 < std::chrono::seconds(20)) {
    if (cam.grab(img, 300) == DriverStatus::Ok) ++ok;
    else std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  CHECK(ok == 3);
  CHECK(cam.counters().reconnects >= 1);
  cam.close();
  g_object_unref(gv);
}

namespace {
// Profile-shaped frames: each frame carries `rows` pure profiles of `points` points with a
// counter that skips one value every 10 profiles.
struct ProfileSource {
  int points = 640;
  int rows = 1;
  std::atomic<uint32_t> counter{0xFFFFF0};  // crosses the 24-bit wrap early
  std::atomic<uint32_t> skipped{0};
  Scaling sc{0.002, 95.0};
};
void profileFill(ArvBuffer* b, void* data, guint32, guint32, ArvPixelFormat) {
  auto* s = static_cast<ProfileSource*>(data);
  size_t unused = 0;
  auto* p = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(b, &unused)));
  const size_t size = static_cast<size_t>(s->points) * 4 * static_cast<size_t>(s->rows);
  std::vector<float> x(static_cast<std::size_t>(s->points)), z(static_cast<std::size_t>(s->points));
  const std::size_t row_bytes = static_cast<std::size_t>(s->points) * 4;
  for (int r = 0; r < s->rows && (static_cast<std::size_t>(r) + 1) * row_bytes <= size; ++r) {
    uint32_t c = s->counter.fetch_add(1) & kProfileCounterMask;
    if (c % 10 == 0) {  // this one is lost on the way
      c = s->counter.fetch_add(1) & kProfileCounterMask;
      s->skipped.fetch_add(1);
    }
    for (int i = 0; i < s->points; ++i) {
      x[static_cast<std::size_t>(i)] = static_cast<float>(-40.0 + 0.1 * i);
      z[static_cast<std::size_t>(i)] = static_cast<float>(100.0 + (c % 50));  // range carries the counter
    }
    const double t = 0.001 * (c % 100000);
    encodeProfile(x.data(), z.data(), nullptr, s->points, Mode::Pure, s->sc, Stamp{c, t, t + 0.0001, 0}, p + r * row_bytes);
  }
}
}  // namespace

TEST_CASE("scanCONTROL end to end through the GigE fake: pure and container frames - lost profiles counted") {
  for (const bool container : {false, true}) {
    ProfileSource src;
    src.rows = container ? 8 : 1;
    ArvGvFakeCamera* gv = startFake(src.points * 4, src.rows, profileFill, &src, 100);
    ScannerConfig c;
    c.backend = ScannerBackend::ScanControl;
    c.address = "127.0.0.1";
    c.points_per_profile = src.points;
    c.profile_mode = container ? "container" : "pure";
    c.scale_mm = 0.002;
    c.offset_mm = 95.0;
    c.buffers = 16;
    ScanControlScanner sc(c, false);  // the fake has no vendor registers
    REQUIRE(sc.open() == DriverStatus::Ok);
    REQUIRE(sc.start() == DriverStatus::Ok);
    Profile p;
    int got = 0;
    uint32_t prev = 0;
    bool ordered = true, ranges_match = true;
    for (int i = 0; i < 200 && got < 40; ++i) {
      if (sc.grab(p, 1000) != DriverStatus::Ok) continue;
      if (got > 0 && ((p.counter - prev) & kProfileCounterMask) == 0) ordered = false;
      prev = p.counter;
      // The decoded range encodes the counter: the right profile's points arrived.
      ranges_match = ranges_match && p.valid[10] && std::abs(p.z_m[10] - (100.0 + (p.counter % 50)) * 1e-3) < 1e-5;
      ++got;
    }
    REQUIRE(got == 40);
    CHECK(ordered);
    CHECK(ranges_match);
    CHECK(p.size() == static_cast<std::size_t>(src.points));
    CHECK(p.valid[static_cast<std::size_t>(src.points - 1)] == 0);  // under the timestamp block
    const auto k = sc.counters();
    CHECK(k.profiles == 40);
    CHECK(k.lost >= 3);  // one in ten skipped by the source (and frames the stream dropped)
    CHECK(k.duplicates == 0);
    sc.close();
    g_object_unref(gv);
  }
}

TEST_CASE("camera-probe grabs N frames from the camera at --address and reports them") {
  MarkerState marker;
  marker.size = 2448u * 2048u;
  ArvGvFakeCamera* gv = startFake(2448, 2048, markerFill, &marker, 25);
  const std::string out = "/tmp/bincell_camera_probe_" + std::to_string(::getpid()) + ".json";
  const std::string cmd = std::string(BINCELL_BIN_DIR) + "/camera-probe --address 127.0.0.1 --set camera.trigger=free_run --frames 12 --json " + out + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  g_object_unref(gv);
  REQUIRE(rc == 0);
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str());
  CHECK(j["frames"] == 12);
  CHECK(j["width"] == 2448);
  CHECK(j["height"] == 2048);
  CHECK(j["pixel_format"] == "Mono8");
  CHECK(j["fps"].get<double>() > 5);
  CHECK(j["mean_grab_ms"].get<double>() > 0);
  // A name that is not a numeric IP is refused before any packet is sent.
  const std::string bad = std::string(BINCELL_BIN_DIR) + "/camera-probe --address cam.local --frames 1 --json " + out + " >/dev/null 2>&1";
  CHECK(WEXITSTATUS(std::system(bad.c_str())) == 2);  // a bad input: exit 2, before anything is opened
  std::remove(out.c_str());
}

TEST_CASE("cell-controller on the real backends: a camera that does not answer is a clear fault - exit 1") {
  // Nothing serves 127.0.0.1 now (this test holds the GigE fake lock): the daemon's hardware
  // rig starts its RSI endpoint, tries the camera by numeric IP and stops with the reason.
  const std::string summary = "/tmp/bincell_hw_summary_" + std::to_string(::getpid()) + ".json";
  const std::string cmd = std::string(BINCELL_BIN_DIR) +
                          "/cell-controller --config " BINCELL_SOURCE_DIR "/config/sim.yaml --set camera.backend=aravis --set camera.address=127.0.0.1 --set camera.timeout_ms=500"
                          " --set scanner.backend=scancontrol --set scanner.address=127.0.0.1 --set rsi.listen_port=0 --set controller.control_socket=\"\""
                          " --set controller.journal=/tmp/bincell_hw_journal.jsonl --summary " + summary + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  CHECK(WEXITSTATUS(rc) == 1);
  std::ifstream in(summary);
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str());
  CHECK(j["final_state"] == "Fault");
  CHECK(j["fault"].get<std::string>().find("cannot open the camera") != std::string::npos);
  CHECK(j["fault"].get<std::string>().find("127.0.0.1") != std::string::npos);
  CHECK(j["camera"]["frames"] == 0);
  CHECK_FALSE(j.contains("bin_empty"));  // the real bin's state is not known
}

namespace {
// A uniform frame of value 77 in whatever 8-bit format the camera is set to.
void uniformFill(ArvBuffer* b, void* data, guint32, guint32, ArvPixelFormat) {
  size_t unused = 0;
  auto* p = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(b, &unused)));
  std::memset(p, 77, *static_cast<size_t*>(data));
}
}  // namespace

TEST_CASE("Bayer frames are converted to grey - software trigger gives one frame per grab - hardware trigger waits") {
  size_t size = 640u * 480u;
  ArvGvFakeCamera* gv = startFake(640, 480, uniformFill, &size, 50);
  CameraConfig c = fakeCameraConfig();
  c.pixel_format = "BayerRG8";
  c.trigger = "software";
  c.hardware_trigger_source = "Line0";  // the fake's input line
  AravisCamera cam(c);
  REQUIRE(cam.open() == DriverStatus::Ok);
  CHECK(cam.pixelFormat() == "BayerRG8");
  REQUIRE(cam.start() == DriverStatus::Ok);
  Image img;
  int ok = 0;
  // Each grab triggers once; under a loaded suite a triggered frame can miss its second.
  for (int i = 0; i < 20 && ok < 5; ++i) ok += cam.grab(img, 1000) == DriverStatus::Ok ? 1 : 0;
  CHECK(ok == 5);
  REQUIRE(img.width == 640);
  // A uniform mosaic demosaics to the same grey everywhere (away from the border).
  CHECK(std::abs(img.at(320, 240) - 77) <= 1);  // fixed-point grey weights may round down
  CHECK(std::abs(img.at(10, 10) - 77) <= 1);
  // Hardware trigger on a line nobody pulses: no frame, a timeout, then software again works.
  cam.stop();
  REQUIRE(cam.setTrigger(TriggerMode::Hardware) == DriverStatus::Ok);
  REQUIRE(cam.start() == DriverStatus::Ok);
  // Drain what was in flight at the switch: a frame cut by stop() can surface late as Corrupt
  // once the stream gives up on its missing packets, so drain until the first timeout.
  DriverStatus s = DriverStatus::Ok;
  for (int i = 0; i < 20 && s != DriverStatus::Timeout; ++i) s = cam.grab(img, 200);
  REQUIRE(s == DriverStatus::Timeout);
  int late_ok = 0;
  for (int i = 0; i < 3; ++i) late_ok += cam.grab(img, 200) == DriverStatus::Ok ? 1 : 0;
  CHECK(late_ok == 0);  // no line pulse, no frame
  cam.close();
  g_object_unref(gv);
}

TEST_CASE("Pixel formats: Mono16, RGB8, BGR8 are converted to grey - others are refused with their name") {
  Image out;
  std::string err;
  // Mono16 (little-endian): the high byte.
  std::vector<uint8_t> m16 = {0x34, 0x12, 0xFF, 0xAB, 0x00, 0x00, 0x01, 0x80};
  REQUIRE(frameToGrey(static_cast<uint32_t>(ARV_PIXEL_FORMAT_MONO_16), m16.data(), m16.size(), 2, 2, out, err));
  CHECK(out.data == std::vector<uint8_t>{0x12, 0xAB, 0x00, 0x80});
  // RGB8 and BGR8: the same red pixel in each order gives the same luminance (0.299 * 255).
  const std::vector<uint8_t> rgb = {255, 0, 0, 0, 255, 0}, bgr = {0, 0, 255, 0, 255, 0};
  REQUIRE(frameToGrey(static_cast<uint32_t>(ARV_PIXEL_FORMAT_RGB_8_PACKED), rgb.data(), rgb.size(), 2, 1, out, err));
  const std::vector<uint8_t> from_rgb = out.data;
  REQUIRE(frameToGrey(static_cast<uint32_t>(ARV_PIXEL_FORMAT_BGR_8_PACKED), bgr.data(), bgr.size(), 2, 1, out, err));
  CHECK(out.data == from_rgb);
  CHECK(std::abs(from_rgb[0] - 76) <= 1);
  CHECK(std::abs(from_rgb[1] - 150) <= 1);
  // Mono8 is copied.
  const std::vector<uint8_t> m8 = {1, 2, 3, 4};
  REQUIRE(frameToGrey(static_cast<uint32_t>(ARV_PIXEL_FORMAT_MONO_8), m8.data(), m8.size(), 2, 2, out, err));
  CHECK(out.data == m8);
  // A format we do not convert: refused with its name, the image untouched.
  std::vector<uint8_t> yuv(8, 9);
  CHECK_FALSE(frameToGrey(static_cast<uint32_t>(ARV_PIXEL_FORMAT_YUV_422_PACKED), yuv.data(), yuv.size(), 2, 2, out, err));
  CHECK_THAT(err, Catch::Contains("YUV422Packed") && Catch::Contains("not converted"));
  CHECK(out.data == m8);
  CHECK_FALSE(frameToGrey(0x12345678u, yuv.data(), yuv.size(), 2, 2, out, err));
  CHECK_THAT(err, Catch::Contains("0x12345678"));
  // A buffer shorter than the format needs.
  CHECK_FALSE(frameToGrey(static_cast<uint32_t>(ARV_PIXEL_FORMAT_RGB_8_PACKED), rgb.data(), 5, 2, 1, out, err));
  CHECK_THAT(err, Catch::Contains("needs 6 bytes, got 5"));
}

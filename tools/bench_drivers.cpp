// bench-drivers: the real drivers' throughput on this machine. Serves Aravis's GigE Vision
// fake camera from this process on 127.0.0.1 at 2448x2048 Mono8, grabs through AravisCamera
// and reports the sustained rate and CPU per frame; then decodes scanCONTROL profiles in each
// mode and reports profiles per second. Prints JSON.
#include <arv.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <vector>

#include "drivers/aravis/aravis_camera.h"
#include "drivers/aravis/scancontrol_profile.h"
#include "io/cpu_time.h"
#include "common/cli.h"
#include "controller/config_loader.h"
#include "io/output_path.h"

using namespace cell;

namespace {
void noFill(ArvBuffer*, void*, guint32, guint32, ArvPixelFormat) {}  // the frame content is not the point here
}  // namespace

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("bench-drivers", "Throughput of the Aravis camera and scanCONTROL drivers against in-process fakes, as JSON.");
  cmd.withConfig();
  int frames = 300, profiles = 200000;
  std::string json_out;
  cmd.option("--frames", frames, "camera frames", {1, 1e7});
  cmd.option("--profiles", profiles, "scanner profiles", {1, 1e9});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output);
  cmd.parse(argc, argv);
  (void)loadConfigOrExit(cmd.common(), "bench-drivers");  // logging

  ArvGvFakeCamera* gv = arv_gv_fake_camera_new("127.0.0.1", "BENCH");
  if (!gv || !arv_gv_fake_camera_is_running(gv)) {
    std::fprintf(stderr, "bench-drivers: cannot serve the GigE fake camera on 127.0.0.1\n");
    return 1;
  }
  ArvFakeCamera* f = arv_gv_fake_camera_get_fake_camera(gv);
  for (guint32 reg : {ARV_FAKE_CAMERA_REGISTER_SENSOR_WIDTH, ARV_FAKE_CAMERA_REGISTER_WIDTH}) arv_fake_camera_write_register(f, reg, 2448);
  for (guint32 reg : {ARV_FAKE_CAMERA_REGISTER_SENSOR_HEIGHT, ARV_FAKE_CAMERA_REGISTER_HEIGHT}) arv_fake_camera_write_register(f, reg, 2048);
  arv_fake_camera_write_register(f, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US, 1000);  // as fast as it goes
  arv_fake_camera_set_fill_pattern(f, noFill, nullptr);
  CameraConfig cc;
  cc.backend = CameraBackend::Aravis;
  cc.address = "127.0.0.1";
  cc.trigger = "free_run";
  cc.buffers = 16;
  AravisCamera cam(cc);
  if (cam.open() != DriverStatus::Ok || cam.start() != DriverStatus::Ok) {
    std::fprintf(stderr, "bench-drivers: %s\n", cam.lastError().c_str());
    return 1;
  }
  Image img;
  for (int i = 0; i < 10; ++i) cam.grab(img, 2000);  // warm-up
  int got = 0;
  const double cpu0 = io::cpuSeconds();
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < frames * 2 && got < frames; ++i) got += cam.grab(img, 2000) == DriverStatus::Ok ? 1 : 0;
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = io::cpuSeconds() - cpu0;  // the fake camera's threads count too: an upper bound
  const auto k = cam.counters();
  cam.close();
  g_object_unref(gv);

  nlohmann::json decode = nlohmann::json::object();
  const scancontrol::Scaling sc{0.002, 95.0};
  for (auto [mode, name, points] : {std::tuple{scancontrol::Mode::Full, "full", 1280}, std::tuple{scancontrol::Mode::Quarter, "quarter", 1280},
                                    std::tuple{scancontrol::Mode::Pure, "pure", 1280}}) {
    std::vector<float> x(1280), z(1280);
    for (int i = 0; i < 1280; ++i) {
      x[static_cast<std::size_t>(i)] = static_cast<float>(-30 + 0.05 * i);
      z[static_cast<std::size_t>(i)] = static_cast<float>(95 + 20 * std::sin(0.01 * i));
    }
    std::vector<uint8_t> buf(static_cast<std::size_t>(points * scancontrol::bytesPerPoint(mode)));
    scancontrol::encodeProfile(x.data(), z.data(), nullptr, points, mode, sc, {1, 0.0, 0.0001, 0}, buf.data());
    Profile p;
    scancontrol::Stamp st;
    double checksum = 0;
    const auto d0 = std::chrono::steady_clock::now();
    for (int i = 0; i < profiles; ++i) {
      scancontrol::decodeProfile(buf.data(), buf.size(), mode, points, sc, p, st);
      checksum += p.z_m[static_cast<std::size_t>(i % 1000)];
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - d0).count();
    decode[name] = {{"points", points}, {"profiles_per_s", profiles / s}, {"checksum", checksum}};
  }
  const nlohmann::json j = {{"camera", {{"width", img.width},
                                        {"height", img.height},
                                        {"frames", got},
                                        {"dropped", k.dropped},
                                        {"fps", got / wall},
                                        {"mb_per_s", got * 2448.0 * 2048.0 / wall / 1e6},
                                        {"cpu_ms_per_frame_incl_fake", 1e3 * cpu / std::max(1, got)}}},
                            {"profile_decode", decode}};
  if (!json_out.empty()) cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-drivers", [&] { return toolMain(argc, argv); });
}

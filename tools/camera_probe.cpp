// camera-probe: opens the configured GigE camera (or the one at --address, by numeric IP, no
// discovery) with the driver the daemon uses, grabs N frames and reports them as JSON.

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "controller/config_loader.h"
#include "drivers/aravis/aravis_camera.h"
#include "io/cpu_time.h"
#include "common/cli.h"
#include "io/output_path.h"

using namespace cell;


int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("camera-probe", "Opens the GigE camera (by numeric IP or the config), grabs N frames and reports, as JSON.");
  cmd.withConfig();
  std::string address, json_out;
  int frames = 10;
  cmd.option("--address", address, "the camera's IPv4 address (default: camera.address)");
  cmd.option("--frames", frames, "frames to grab", {1, 1e7});
  cmd.path("--json", json_out, "write the figures here", cell::cli::PathKind::Output, cell::cli::Need::Required);
  cmd.parse(argc, argv);
  auto common = cmd.common();

  if (!address.empty()) {
    common.overrides.push_back("camera.backend=aravis");
    common.overrides.push_back("camera.address=" + address);
  }
  CellConfig cfg = loadConfigOrExit(common, "camera-probe");
  if (cfg.camera.backend != CameraBackend::Aravis) {
    std::fprintf(stderr, "camera-probe: camera.backend is '%s'; give --address IP or a config with camera.backend: aravis\n",
                 toString(cfg.camera.backend));
    return 2;
  }
  AravisCamera cam(cfg.camera);
  if (cam.open() != DriverStatus::Ok || cam.start() != DriverStatus::Ok) {
    std::fprintf(stderr, "camera-probe: %s\n", cam.lastError().c_str());
    return 1;
  }
  Image img;
  int got = 0;
  double grab_ms = 0;
  const double cpu0 = io::cpuSeconds();
  const auto t0 = std::chrono::steady_clock::now();
  for (int attempts = 0; got < frames && attempts < frames * 4; ++attempts) {
    const auto g0 = std::chrono::steady_clock::now();
    const DriverStatus s = cam.grab(img, cfg.camera.timeout_ms);
    if (s == DriverStatus::Ok) {
      grab_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - g0).count();
      ++got;
    } else if (s == DriverStatus::Disconnected) {
      std::fprintf(stderr, "camera-probe: %s\n", cam.lastError().c_str());
      break;
    }
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = io::cpuSeconds() - cpu0;
  const auto k = cam.counters();
  const nlohmann::json j = {{"frames", got},
                            {"dropped", k.dropped},
                            {"timeouts", k.timeouts},
                            {"width", img.width},
                            {"height", img.height},
                            {"pixel_format", cam.pixelFormat()},
                            {"fps", wall > 0 ? got / wall : 0.0},
                            {"mean_grab_ms", got ? grab_ms / got : 0.0},
                            {"cpu_ms_per_frame", got ? 1e3 * cpu / got : 0.0}};
  cam.close();
  cell::io::writeText(json_out, j.dump(1) + "\n");
  std::cout << j.dump(1) << std::endl;
  return got == frames ? 0 : 1;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("camera-probe", [&] { return toolMain(argc, argv); });
}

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
#include "io/tool_args.h"

using namespace cell;


int main(int argc, char** argv) {
  auto common = parseCommonArgs(argc, argv);
  io::ToolArgs args("camera-probe", common.rest,
                    "usage: camera-probe [--config FILE] [--set k=v]... [--address IP] --frames N --json OUT");
  const std::string address = args.value("--address");
  const int frames = static_cast<int>(args.number("--frames", 10));
  const std::string json_out = args.value("--json");
  args.finish();
  if (json_out.empty()) args.die("--json OUT is required");
  if (frames < 1) args.die("--frames must be at least 1");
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
  std::ofstream(json_out) << j.dump(1) << "\n";
  std::cout << j.dump(1) << std::endl;
  return got == frames ? 0 : 1;
}

// cell-snapshot: the latest camera view with the cell's detections, approach normals and
// picked/failed/skipped marks, and a top view of the segmented cloud, as PNG files. From the
// live bus (waits for a view and a cloud) or from an LCM log (the last ones in it).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <lcm/lcm-cpp.hpp>

#include "controller/config_loader.h"
#include "common/cli.h"
#include "io/output_path.h"
#include "monitor/snapshot.h"

using namespace cell;

int toolMain(int argc, char** argv) {
  cell::cli::Command cmd("cell-snapshot", "Writes the latest camera view with detections and the top view of the last scan as PNGs.");
  cmd.withConfig();
  std::string url, log_path, out;
  double timeout_s = 60;
  cmd.option("--lcm-url", url, "read the live bus at this LCM URL");
  cmd.path("--log", log_path, "read an LCM log file instead", cell::cli::PathKind::Input);
  cmd.path("--out", out, "folder for camera.png and top.png", cell::cli::PathKind::OutputDir, cell::cli::Need::Required);
  cmd.option("--timeout", timeout_s, "give up after S seconds", {0.1, 86400});
  cmd.excludes("--lcm-url", "--log");
  cmd.parse(argc, argv);
  auto common = cmd.common();

  const CellConfig cfg = loadConfigOrExit(common, "cell-snapshot");
  monitor::TelemetryModel model(cfg.telemetry.channel_prefix);
  if (!log_path.empty()) {
    lcm::LogFile log(log_path, "r");
    if (!log.good()) {
      std::fprintf(stderr, "cell-snapshot: cannot read %s\n", log_path.c_str());
      return 2;
    }
    for (const lcm::LogEvent* e = log.readNextEvent(); e; e = log.readNextEvent()) model.feed(e->channel, e->data, e->datalen);
  } else {
    if (url.empty()) url = cfg.telemetry.lcm_url;
    lcm::LCM bus(url);
    if (!bus.good()) {
      std::fprintf(stderr, "cell-snapshot: cannot open LCM at %s\n", url.c_str());
      return 2;
    }
    bus.subscribeFunction(cfg.telemetry.channel_prefix + ".*",
                          +[](const lcm::ReceiveBuffer* rb, const std::string& ch, monitor::TelemetryModel* m) { m->feed(ch, rb->data, static_cast<int>(rb->data_size)); },
                          &model);
    const auto t0 = std::chrono::steady_clock::now();
    while (!(model.has("VIEW") && model.has("CLOUD")) && std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(timeout_s))
      bus.handleTimeout(100);
  }
  try {
    const auto j = monitor::writeSnapshot(model, out, 800, 600, 0.95, 10.0, &cfg.bin);
    std::cout << j.dump(1) << std::endl;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cell-snapshot: %s\n", e.what());
    return 1;
  }
  return 0;
}

int main(int argc, char** argv) {
  return cell::cli::runMain("cell-snapshot", [&] { return toolMain(argc, argv); });
}

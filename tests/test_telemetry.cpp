#include <catch2/catch.hpp>
#include <bincell/cell_state_t.hpp>
#include <bincell/detections_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <lcm/lcm-cpp.hpp>
#include <thread>

#include "controller/cell_controller.h"
#include "controller/config_loader.h"
#include "controller/sim_rig.h"
#include "controller/telemetry_observer.h"

using namespace cell;

namespace {
// Handlers are plain functions with a context (subscribeFunction): GCC 12's UBSan reports the
// LCM C++ wrapper's call through a handler *method* as a misaligned member access although the
// subscription is valid (a four-line program with memq and one method handler shows the same),
// which would stop the sanitizer build here.
struct Collector {
  std::vector<std::string> states;
  int picks_ok = 0;
  int detections = 0;
  std::string scale_mode;
  double voxel_m = 0, noise_m = 0;
  int refused_with_reason = 0, refused = 0, bad_fields = 0;
  int health = 0;
  int corrupt = 0;
  static void onState(const lcm::ReceiveBuffer*, const std::string&, const bincell::cell_state_t* m, Collector* c) {
    c->states.push_back(m->state);
  }
  static void onPick(const lcm::ReceiveBuffer*, const std::string&, const bincell::pick_result_t* m, Collector* c) {
    c->picks_ok += m->success ? 1 : 0;
  }
  static void onDet(const lcm::ReceiveBuffer*, const std::string&, const bincell::detections_t* m, Collector* c) {
    c->detections += m->n;
    c->scale_mode = m->scale_mode;
    c->voxel_m = m->voxel_m;
    c->noise_m = std::max(c->noise_m, m->noise_m);  // 0 on a scan with too few points to measure
    for (const auto& d : m->items) {
      // Cylinders say how many pieces they are and how much of them is seen; top faces where
      // their circle came from.
      const bool cylinder = d.kind == "cylinder";
      if (cylinder ? (d.pieces < 1 || d.length_seen_m <= 0 || d.length_seen_m > d.length_m + 1e-9) : d.circle_from.empty())
        ++c->bad_fields;
      if (d.graspable) continue;
      ++c->refused;
      c->refused_with_reason += d.refusal.empty() ? 0 : 1;
    }
    if (m->stages < 5) ++c->corrupt;
  }
  static void onHealth(const lcm::ReceiveBuffer*, const std::string&, const bincell::rsi_health_t*, Collector* c) { ++c->health; }
};
}  // namespace

TEST_CASE("Telemetry over memq: transitions / picks / detections and RSI health from a run") {
  CellConfig cfg = loadConfig(BINCELL_SOURCE_DIR "/tests/data/cell_test.yaml",
                              {"sim.objects=2", "controller.journal=/tmp/bincell_tm_journal.jsonl", "telemetry.lcm_url=memq://"});
  std::remove(cfg.controller.journal.c_str());
  SimRig rig(cfg);
  rig.start(cfg.sim.seed);
  Telemetry tm(cfg.telemetry);
  REQUIRE(tm.enabled());
  Collector col;
  tm.bus()->subscribeFunction("BINCELL_STATE", &Collector::onState, &col);
  tm.bus()->subscribeFunction("BINCELL_PICK", &Collector::onPick, &col);
  tm.bus()->subscribeFunction("BINCELL_DETECTIONS", &Collector::onDet, &col);
  tm.bus()->subscribeFunction("BINCELL_RSI", &Collector::onHealth, &col);
  std::atomic<bool> done{false};
  std::thread handler([&] {
    while (!done.load()) tm.bus()->handleTimeout(20);
  });
  Journal journal(cfg.controller.journal);
  CellController ctl(cfg, rig.devices(), journal, telemetryObserver(tm, rig.objectsTotal()));
  std::atomic<bool> stop{false};
  CHECK(ctl.run(stop) == State::Done);
  publishRsiHealth(tm, rig.endpoint());
  for (int i = 0; i < 100 && col.health == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  done.store(true);
  handler.join();
  CHECK(col.picks_ok == 2);
  CHECK(col.detections >= 2);
  // The scale the scans were processed at: the simulated laser's, measured (auto).
  CHECK(col.scale_mode == "auto");
  CHECK(col.voxel_m == Approx(0.002));
  CHECK(col.noise_m > 0.0);
  CHECK(col.noise_m < 0.0005);
  CHECK(col.refused_with_reason == col.refused);  // every refusal says why
  CHECK(col.bad_fields == 0);
  CHECK(col.corrupt == 0);
  CHECK(col.health == 1);
  REQUIRE_FALSE(col.states.empty());
  CHECK(col.states.front() == "WaitRobot");
  CHECK(col.states.back() == "Done");
  CHECK(tm.dropped() == 0);
}

TEST_CASE("A full telemetry queue drops and counts instead of blocking - a corrupt message is rejected") {
  TelemetryConfig c;
  c.lcm_url = "memq://";
  c.queue_capacity = 1;
  Telemetry tm(c);
  int ok = 0;
  for (int i = 0; i < 5000; ++i) ok += tm.publish("X", std::vector<uint8_t>(64, 1)) ? 1 : 0;
  // Dropped, not waited for: a publish that waited for room would have dropped nothing (and a
  // blocked one would meet CTest's timeout). How long it took is the scheduler's business.
  CHECK(tm.dropped() > 0);
  CHECK(static_cast<uint64_t>(ok) + tm.dropped() == 5000);
  // Decoding a truncated or garbage buffer fails cleanly.
  bincell::cell_state_t m;
  m.state = "Scan";
  std::vector<uint8_t> buf(static_cast<std::size_t>(m.getEncodedSize()));
  m.encode(buf.data(), 0, static_cast<int>(buf.size()));
  bincell::cell_state_t back;
  CHECK(back.decode(buf.data(), 0, static_cast<int>(buf.size())) > 0);
  CHECK(back.state == "Scan");
  CHECK(back.decode(buf.data(), 0, static_cast<int>(buf.size()) / 2) < 0);
  buf[0] ^= 0xFF;  // wrong fingerprint
  CHECK(back.decode(buf.data(), 0, static_cast<int>(buf.size())) < 0);
  TelemetryConfig off;
  off.lcm_url = "";
  Telemetry none(off);
  CHECK_FALSE(none.enabled());
  CHECK_FALSE(none.publish("X", {}));
  TelemetryConfig bad;
  bad.lcm_url = "nonsense://x";
  CHECK_THROWS(Telemetry(bad));
}

#include <catch2/catch.hpp>
#include <chrono>
#include <cstring>
#include <thread>

#include "drivers/mock/mock_sensors.h"

using namespace cell;

namespace {
struct SmallCell {
  BinGeometry bin;
  FramesConfig frames;
  CameraConfig camera;
  ScannerConfig scanner;
  SimConfig sim;
  SmallCell() {
    camera.intrinsics.k = {320, 256, 300, 300, 159.5, 127.5, 0, 0, 0, 0, 0};
    scanner.points_per_profile = 256;
    scanner.rate_hz = 1000;
    sim.objects = 12;
  }
};
// A flange pose that does not move: above the bin centre, looking down.
sim::FlangePoseFn still(const BinGeometry& bin) {
  const Pose p = bin.T_B_bin.pose() * poseFromXyzAbc({0, 0, 0.75}, {0, 0, 180});
  return [p](int64_t) { return p; };
}
}  // namespace

TEST_CASE("24-bit profile counter wraps and gaps count lost profiles") {
  CHECK(profilesLost(5, 6) == 0);
  CHECK(profilesLost(5, 9) == 3);
  CHECK(profilesLost(kProfileCounterMask, 0) == 0);
  CHECK(profilesLost(kProfileCounterMask - 1, 1) == 2);
  CHECK(nextFrameId(65535) == 1);
  CHECK(nextFrameId(0) == 1);

  SmallCell c;
  sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
  cell.generate(1);
  ManualClock clock;
  MockScanner scanner(cell, c.scanner, still(c.bin), clock, 7);
  REQUIRE(scanner.open() == DriverStatus::Ok);
  REQUIRE(scanner.start() == DriverStatus::Ok);
  scanner.setCounter(kProfileCounterMask - 2);
  Profile p;
  std::vector<uint32_t> counters;
  for (int i = 0; i < 5; ++i) {
    clock.advanceNs(1'000'000);
    REQUIRE(scanner.grab(p, 100) == DriverStatus::Ok);
    counters.push_back(p.counter);
  }
  CHECK(counters == std::vector<uint32_t>{kProfileCounterMask - 2, kProfileCounterMask - 1,
                                          kProfileCounterMask, 0, 1});
}

TEST_CASE("Same seed gives byte-identical truth / scan and image") {
  SmallCell c;
  auto run = [&](uint64_t seed, std::string& truth, std::vector<float>& z, std::vector<uint8_t>& px) {
    sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
    cell.generate(seed);
    truth = cell.world().truthJson();
    ManualClock clock;
    MockScanner scanner(cell, c.scanner, still(c.bin), clock, seed);
    MockCamera camera(cell, c.camera, still(c.bin), clock, seed);
    scanner.open();
    scanner.start();
    camera.open();
    camera.start();
    Profile p;
    for (int i = 0; i < 20; ++i) {
      clock.advanceNs(1'000'000);
      REQUIRE(scanner.grab(p, 100) == DriverStatus::Ok);
      z.insert(z.end(), p.z_m.begin(), p.z_m.end());
    }
    Image img;
    REQUIRE(camera.grab(img, 100) == DriverStatus::Ok);
    px = img.data;
  };
  std::string t1, t2;
  std::vector<float> z1, z2;
  std::vector<uint8_t> i1, i2;
  run(11, t1, z1, i1);
  run(11, t2, z2, i2);
  CHECK(t1 == t2);
  REQUIRE(z1.size() == z2.size());
  CHECK(std::memcmp(z1.data(), z2.data(), z1.size() * sizeof(float)) == 0);  // NaNs compare by bits
  CHECK(i1 == i2);
}

TEST_CASE("Mock scanner faults: timeouts / lost and duplicated profiles / disconnect / corruption") {
  SmallCell c;
  sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
  cell.generate(2);
  ManualClock clock;
  MockScanner scanner(cell, c.scanner, still(c.bin), clock, 3);
  Profile p;
  CHECK(scanner.grab(p, 10) == DriverStatus::NotOpen);
  REQUIRE(scanner.open() == DriverStatus::Ok);
  CHECK(scanner.grab(p, 10) == DriverStatus::NotStarted);
  REQUIRE(scanner.start() == DriverStatus::Ok);

  SensorFaults f;
  f.drop_probability = 0.3;
  f.duplicate_probability = 0.1;
  scanner.setFaults(f);
  uint32_t prev = 0;
  bool first = true;
  uint64_t gaps = 0, dups = 0;
  for (int i = 0; i < 300; ++i) {
    clock.advanceNs(2'000'000);
    REQUIRE(scanner.grab(p, 50) == DriverStatus::Ok);
    if (!first) {
      if (p.counter == prev) ++dups;
      else gaps += profilesLost(prev, p.counter);
    }
    prev = p.counter;
    first = false;
  }
  CHECK(gaps == scanner.counters().lost);
  CHECK(dups == scanner.counters().duplicates);
  CHECK(gaps > 50);
  CHECK(dups > 5);

  // Timeouts: the grab waits out its timeout on the clock and reports Timeout.
  f = {};
  f.timeout_probability = 1.0;
  scanner.setFaults(f);
  std::thread ticker([&] {
    for (int i = 0; i < 200; ++i) {
      clock.advanceNs(1'000'000);
      std::this_thread::sleep_for(std::chrono::microseconds(50));
    }
  });
  CHECK(scanner.grab(p, 20) == DriverStatus::Timeout);
  ticker.join();
  CHECK(scanner.counters().timeouts == 1);

  // Disconnect after 2 deliveries; back after reconnect_after_ms, with a restart.
  f = {};
  f.disconnect_after = 0;
  f.reconnect_after_ms = 100;
  scanner.setFaults(f);
  CHECK(scanner.grab(p, 20) == DriverStatus::Disconnected);
  CHECK(scanner.start() == DriverStatus::Disconnected);
  clock.advanceNs(150'000'000);
  CHECK(scanner.start() == DriverStatus::Ok);
  clock.advanceNs(10'000'000);
  CHECK(scanner.grab(p, 20) == DriverStatus::Ok);

  f = {};
  f.corrupt_probability = 1.0;
  scanner.setFaults(f);
  clock.advanceNs(10'000'000);
  CHECK(scanner.grab(p, 20) == DriverStatus::Corrupt);
  CHECK(scanner.counters().corrupt == 1);
}

TEST_CASE("Mock camera: frame ids / drops / jitter / settings and disconnect") {
  SmallCell c;
  sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
  cell.generate(4);
  ManualClock clock(1'000'000'000);
  MockCamera cam(cell, c.camera, still(c.bin), clock, 5);
  Image img;
  CHECK(cam.setExposureUs(1000) == DriverStatus::NotOpen);
  REQUIRE(cam.open() == DriverStatus::Ok);
  CHECK(cam.setExposureUs(0) == DriverStatus::InvalidArgument);
  CHECK(cam.setGainDb(6) == DriverStatus::Ok);
  CHECK(cam.setTrigger(TriggerMode::Software) == DriverStatus::Ok);
  REQUIRE(cam.start() == DriverStatus::Ok);
  REQUIRE(cam.grab(img, 100) == DriverStatus::Ok);
  CHECK(img.width == 320);
  CHECK(img.height == 256);
  CHECK(img.frame_id == 1);
  SensorFaults f;
  f.drop_probability = 0.5;
  f.clock_jitter_us = 100;
  cam.setFaults(f);
  uint16_t prev = img.frame_id;
  uint64_t lost = 0;
  bool jittered = false;
  for (int i = 0; i < 20; ++i) {
    const int64_t now = clock.nowNs();
    REQUIRE(cam.grab(img, 100) == DriverStatus::Ok);
    lost += static_cast<uint16_t>(img.frame_id - prev) - 1u;
    prev = img.frame_id;
    jittered |= img.stamp_ns != now;
  }
  CHECK(lost == cam.counters().dropped);
  CHECK(lost > 0);
  CHECK(jittered);
  f = {};
  f.disconnect_after = 0;
  cam.setFaults(f);
  CHECK(cam.grab(img, 100) == DriverStatus::Disconnected);
}

TEST_CASE("A nudge shows up in the next scan and the next image") {
  SmallCell c;
  c.sim.nudge_probability = 1.0;
  c.sim.objects = 30;
  c.sim.range_noise_m = 0;
  c.sim.camera_noise = 0;
  c.sim.outlier_fraction = 0;
  sim::SimCell cell(c.bin, c.frames, c.camera, c.scanner, c.sim);
  cell.generate(8);
  ManualClock clock;
  MockCamera cam(cell, c.camera, still(c.bin), clock, 1);
  cam.open();
  cam.start();
  Image before, after;
  REQUIRE(cam.grab(before, 100) == DriverStatus::Ok);
  // Scan the same line before and after.
  const Pose T_B_L = still(c.bin)(0) * c.frames.T_E_L.pose();
  Profile pb, pa;
  Rng r1(9), r2(9);
  // Lift an object that touches others: find one whose lift moves a neighbour.
  std::vector<int> moved;
  Rng rng(4);
  int lifted = -1;
  for (int i = 0; i < static_cast<int>(cell.world().objects().size()) && moved.empty(); ++i) {
    sim::World copy = cell.world();
    Rng probe(4);
    if (!sim::liftObject(copy, i, c.sim, probe).empty()) lifted = i;
    if (lifted >= 0) {
      // Scan through the neighbour that will move, before and after the lift.
      const int neighbour = sim::liftObject(copy = cell.world(), i, c.sim, probe = Rng(4)).front();
      const Eigen::Vector3d nc = cell.world().objects()[neighbour].T_B_O.translation();
      Pose through = T_B_L;
      through.translation().x() = nc.x();
      through.translation().y() = nc.y();
      cell.scanner().render(cell.world(), through, r1, pb);
      moved = sim::liftObject(cell.world(), i, c.sim, rng);
      cell.scanner().render(cell.world(), through, r2, pa);
    }
  }
  REQUIRE(lifted >= 0);
  REQUIRE_FALSE(moved.empty());
  REQUIRE(cam.grab(after, 100) == DriverStatus::Ok);
  int changed_px = 0;
  for (std::size_t i = 0; i < before.data.size(); ++i)
    changed_px += std::abs(before.data[i] - after.data[i]) > 20 ? 1 : 0;
  CHECK(changed_px > 50);
  int changed_pts = 0;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    if (pa.valid[i] != pb.valid[i] || (pa.valid[i] && std::abs(pa.z_m[i] - pb.z_m[i]) > 0.002f)) ++changed_pts;
  }
  CHECK(changed_pts > 5);
}

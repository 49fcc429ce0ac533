// Command-line behaviour of the tools: exit codes, outputs, smoke runs of the benchmarks.
#include <catch2/catch.hpp>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include <random>

#include "bench/alloc_counter.h"  // hooked(): whether rsi-bench counts in this build
#include "common/rng.h"
#include "controller/config_loader.h"
#include "controller/journal.h"
#include "io/cloud_io.h"
#include "io/depth_scene.h"
#include "io/plot.h"

namespace {
const std::string kBin = BINCELL_BIN_DIR;

struct Run {
  int status = -1;
  std::string out;
};

Run run(const std::string& cmd) {
  Run r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  REQUIRE(p);
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
}  // namespace

TEST_CASE("A simulated cell starts with an empty gripper whatever the journal says a killed run left on it") {
  const std::string path = "/tmp/bincell_sim_gripper.jsonl";
  std::remove(path.c_str());
  {
    cell::Journal j(path);
    j.openBin("sim seed 1, 0 mixed objects", true);
    REQUIRE(j.markPartOnGripper("robot link lost during motion"));
  }
  REQUIRE(cell::readJournal(path).part_on_gripper);
  const Run r = run(kBin + "/cell-controller --config " BINCELL_SOURCE_DIR "/config/sim.yaml --set sim.lockstep=true --set sim.objects=0 "
                    "--set controller.journal=" + path + " --set controller.control_socket=/tmp/bincell_sim_gripper.sock");
  CHECK(r.status == 0);
  CHECK_THAT(r.out, Catch::Contains("simulated cell starts with it empty") && Catch::Contains("bin empty") &&
                        !Catch::Contains("-> Paused"));
  CHECK_FALSE(cell::readJournal(path).part_on_gripper);
  std::remove(path.c_str());
}

TEST_CASE("cell-controller --check-config: 0 for a good file / 2 naming the key for a bad one") {
  const Run good = run(kBin + "/cell-controller --config " BINCELL_SOURCE_DIR "/config/sim.yaml --check-config");
  CHECK(good.status == 0);
  std::ofstream("/tmp/bincell_bad.yaml") << "sim:\n  objects: many\ncamera:\n  backend: sim\nscanner:\n  backend: sim\n";
  const Run bad = run(kBin + "/cell-controller --config /tmp/bincell_bad.yaml --check-config");
  CHECK(bad.status == 2);
  CHECK_THAT(bad.out, Catch::Contains("sim.objects") && Catch::Contains("/tmp/bincell_bad.yaml:2"));
  const Run badset = run(kBin + "/cell-controller --config " BINCELL_SOURCE_DIR "/config/sim.yaml --check-config --set scanner.rate_hz=0");
  CHECK(badset.status == 2);
  CHECK_THAT(badset.out, Catch::Contains("scanner.rate_hz"));
}

TEST_CASE("cell-perceive works on a table-top cloud in metres with NaNs (--no-crop)") {
  // A depth camera's view (camera frame, z forward) of a lying can, r = 30 mm, 0.6 m away,
  // on a table, with NaN holes, written as ASCII PCD.
  cell::Rng rng(1);
  std::ofstream f("/tmp/bincell_tabletop.pcd");
  const int w = 160, h = 120;
  f << "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << w << "\nHEIGHT " << h
    << "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << w * h << "\nDATA ascii\n";
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const double x = (u - w / 2) * 0.001, y = (v - h / 2) * 0.001;
      if (rng.bernoulli(0.05)) {
        f << "nan nan nan\n";
        continue;
      }
      // Can axis along x at z = 0.6 + 0.03 behind its front surface; table plane at z = 0.64.
      double z = 0.64;
      if (std::abs(y) < 0.03 && std::abs(x) < 0.05) z = 0.63 - std::sqrt(0.03 * 0.03 - y * y);
      f << x << " " << y << " " << z + rng.normal(0, 0.0001) << "\n";
    }
  }
  f.close();
  const Run r = run(kBin + "/cell-perceive --no-crop --cloud /tmp/bincell_tabletop.pcd --set perception.voxel_m=0.0015 --json -");
  REQUIRE(r.status == 0);
  const auto j = nlohmann::json::parse(r.out);
  bool found = false;
  for (const auto& o : j["objects"]) {
    if (o["kind"] == "cylinder" && std::abs(o["radius_m"].get<double>() - 0.03) < 0.001) {
      found = true;
      CHECK(std::abs(std::abs(o["axis"][0].get<double>()) - 1.0) < 0.01);
      CHECK(o["approach_normal"][2].get<double>() < -0.95);  // towards the camera at the origin
    }
  }
  CHECK(found);
  CHECK(j["timings_ms"].contains("regions"));
  const Run missing = run(kBin + "/cell-perceive --cloud /nonexistent.pcd --json -");
  CHECK(missing.status == 2);
  CHECK_THAT(missing.out, Catch::Contains("/nonexistent.pcd"));
}

TEST_CASE("cell-sim-scene: outputs exist and the same seed gives identical files") {
  const Run a = run(kBin + "/cell-sim-scene --seed 5 --objects 8 --out /tmp/bincell_scene_a --no-image");
  const Run b = run(kBin + "/cell-sim-scene --seed 5 --objects 8 --out /tmp/bincell_scene_b --no-image");
  REQUIRE(a.status == 0);
  REQUIRE(b.status == 0);
  const auto ja = nlohmann::json::parse(a.out);
  CHECK(ja["objects"] == 8);
  CHECK(ja["points"].get<int>() > 100000);
  CHECK(slurp("/tmp/bincell_scene_a/truth.json") == slurp("/tmp/bincell_scene_b/truth.json"));
  CHECK(slurp("/tmp/bincell_scene_a/scan.pcd") == slurp("/tmp/bincell_scene_b/scan.pcd"));
  CHECK(run(kBin + "/cell-sim-scene --objects 3").status == 2);  // --out missing
}

TEST_CASE("cell-perceive finds the same objects in a bin scan written in each PCD encoding") {
  std::vector<nlohmann::json> found;
  for (const std::string e : {"ascii", "binary", "binary_compressed"}) {
    const std::string dir = "/tmp/bincell_enc_" + e;
    REQUIRE(run(kBin + "/cell-sim-scene --seed 3 --objects 6 --no-image --pcd-encoding " + e + " --out " + dir).status == 0);
    CHECK_THAT(slurp(dir + "/scan.pcd").substr(0, 400), Catch::Contains("DATA " + e + "\n"));
    const Run r = run(kBin + "/cell-perceive --cloud " + dir + "/scan.pcd --json -");
    REQUIRE(r.status == 0);
    found.push_back(nlohmann::json::parse(r.out));
  }
  REQUIRE(found[0]["objects"].size() >= 3);
  for (std::size_t k = 1; k < found.size(); ++k) {
    REQUIRE(found[k]["objects"].size() == found[0]["objects"].size());
    CHECK(found[k]["points"] == found[0]["points"]);
    for (std::size_t i = 0; i < found[0]["objects"].size(); ++i) {
      const auto& a = found[0]["objects"][i];
      const auto& b = found[k]["objects"][i];
      CHECK(a["kind"] == b["kind"]);
      for (int c = 0; c < 3; ++c)  // ascii keeps 8 digits: the same points to 1e-7 m
        CHECK(std::abs(a["centroid_m"][c].get<double>() - b["centroid_m"][c].get<double>()) < 1e-5);
    }
  }
  CHECK(run(kBin + "/cell-sim-scene --objects 3 --out /tmp/bincell_enc_x --pcd-encoding lzf").status == 2);
}

TEST_CASE("The shipped config finds cylinders in a laser bin scan and in a millimetre-noise depth camera's cloud (scale auto)") {
  // The laser bin: the scale stays the configured one.
  REQUIRE(run(kBin + "/cell-sim-scene --config config/cell.yaml --set camera.backend=sim --set scanner.backend=sim "
                     "--seed 4 --objects 8 --no-image --out /tmp/bincell_scale_laser").status == 0);
  const Run laser = run(kBin + "/cell-perceive --config config/cell.yaml --cloud /tmp/bincell_scale_laser/scan.pcd --json -");
  REQUIRE(laser.status == 0);
  const auto jl = nlohmann::json::parse(laser.out);
  CHECK(jl["scale"]["mode"] == "auto");
  CHECK(jl["scale"]["voxel_m"].get<double>() == Approx(0.002));
  CHECK(jl["scale"]["noise_m"].get<double>() < 0.0003);
  int laser_graspable = 0;
  for (const auto& o : jl["objects"]) laser_graspable += o["graspable"].get<bool>() ? 1 : 0;
  CHECK(laser_graspable >= 4);
  // A stereo-like camera 0.5-1 m above a table (its own frame, 1-2 mm noise): a standing can
  // (by its top) and a lying tube, each found within 2 mm of its radius and 1.5 deg of its
  // axis, and every graspable detection is one of them.
  for (const double dist : {0.5, 0.7, 1.0}) {
    CAPTURE(dist);
    cell::io::DepthSensorModel m;
    m.distance_m = dist;
    m.noise_m = 0.0015;
    m.tilt_deg = 25;
    std::vector<cell::sim::SimObject> objs;
    objs.push_back(cell::sim::SimObject::cylinder(0, cell::sim::ObjectKind::Can, cell::sim::Material::DarkMatte, 0.033, 0.11));
    objs[0].T_B_O = Eigen::Translation3d(-0.06, 0.01, 0.055) * Eigen::Isometry3d::Identity();
    objs.push_back(cell::sim::SimObject::cylinder(1, cell::sim::ObjectKind::Tube, cell::sim::Material::DarkMatte, 0.03, 0.16));
    objs[1].T_B_O = Eigen::Translation3d(0.08, -0.01, 0.03) * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd(cell::kPi / 2, Eigen::Vector3d::UnitY());
    const cell::io::DepthScene scene = cell::io::renderDepthScene(m, objs, 7);
    const std::string pcd = "/tmp/bincell_scale_depth.pcd";
    cell::io::writePcd(pcd, scene.cloud, cell::io::PcdEncoding::BinaryCompressed);
    const Run r = run(kBin + "/cell-perceive --config config/cell.yaml --no-crop --cloud " + pcd + " --json -");
    REQUIRE(r.status == 0);
    const auto j = nlohmann::json::parse(r.out);
    CHECK(j["scale"]["noise_m"].get<double>() > 0.0005);  // it saw the sensor's noise
    bool found[2] = {false, false};
    int graspable = 0, graspable_ok = 0;
    for (const auto& o : j["objects"]) {
      const Eigen::Vector3d c = scene.T_W_S * Eigen::Vector3d(o["centroid_m"][0], o["centroid_m"][1], o["centroid_m"][2]);
      const Eigen::Vector3d a = scene.T_W_S.linear() * Eigen::Vector3d(o["axis"][0], o["axis"][1], o["axis"][2]);
      bool ok = false;
      for (int k = 0; k < 2; ++k) {
        const auto& t = objs[static_cast<std::size_t>(k)];
        const double ang = cell::rad2deg(std::acos(std::min(1.0, std::abs(a.dot(t.axis())))));
        const double dr = std::abs(o["radius_m"].get<double>() - t.radius);
        const bool surface = o["kind"] == "cylinder" ? std::abs(t.surfaceDistance(c)) < 0.003
                                                     : (c - t.T_B_O * Eigen::Vector3d(0, 0, t.length / 2)).norm() < t.radius;
        if (surface && ang < 5 && dr < 0.004) ok = true;
        // The lying tube by its side; the standing can by its top (its side, also seen, is the
        // same object: one detection).
        if (surface && ang < 1.5 && dr < 0.002 && (o["kind"] == "cylinder") == (k == 1)) found[k] = true;
      }
      if (o["graspable"].get<bool>()) {
        ++graspable;
        graspable_ok += ok ? 1 : 0;
      }
    }
    CHECK(found[0]);
    CHECK(found[1]);
    CHECK(graspable >= 2);
    CHECK(graspable_ok == graspable);
    // The same cloud at the fixed laser scales: what a user of another sensor met before.
    // Auto grew the scales from the configured ones (at least the inlier band, for 1.5 mm noise);
    // fixed runs exactly at the configured ones.
    CHECK(j["scale"]["inlier_m"].get<double>() > 0.0008);
    const Run fixed = run(kBin + "/cell-perceive --config config/cell.yaml --set perception.scale=fixed --no-crop --cloud " + pcd + " --json -");
    REQUIRE(fixed.status == 0);
    const auto jf = nlohmann::json::parse(fixed.out);
    CHECK(jf["scale"]["mode"] == "fixed");
    CHECK(jf["scale"]["voxel_m"].get<double>() == Approx(0.002));
    CHECK(jf["scale"]["normal_radius_m"].get<double>() == Approx(0.005));
    CHECK(jf["scale"]["inlier_m"].get<double>() == Approx(0.0008));
  }
}

TEST_CASE("bench-fit --quick runs and reports every case (smoke)") {
  const Run r = run(kBin + "/bench-fit --quick --json /tmp/bincell_fit.json");
  REQUIRE(r.status == 0);
  const auto j = nlohmann::json::parse(slurp("/tmp/bincell_fit.json"));
  REQUIRE(j["cases"].size() == 3);
  for (const auto& c : j["cases"]) {
    CHECK(c["ours_axis_deg"].get<double>() < 1.0);
    CHECK(c["ours_radius_mm"].get<double>() < 0.5);
  }
}

TEST_CASE("bench-accuracy --quick runs and reports every experiment (smoke)") {
  const Run r = run(kBin + "/bench-accuracy --seed 1 --quick --json /tmp/bincell_acc.json");
  REQUIRE(r.status == 0);
  const auto j = nlohmann::json::parse(slurp("/tmp/bincell_acc.json"));
  for (const char* m : {"msac", "ransac", "deterministic", "pcl"}) CHECK(j["single_pellet"].contains(m));
  CHECK(j["outlier_sweep"].size() == 8);
  CHECK(j["standing"].contains("detection_rate"));
  CHECK(j["pick_accuracy"]["pellets"].get<double>() > 0.5);
  CHECK(j["pick_accuracy"]["general"].get<double>() > 0.5);
  // The realistic bins: every figure a share, the standing ones present in every bin.
  for (const char* sec : {"realistic", "realistic_image"}) {
    CAPTURE(sec);
    for (const char* k : {"pick_accuracy", "precision", "recall"}) {
      const double v = j[sec][k].get<double>();
      CHECK(v > 0.5);
      CHECK(v <= 1.0);
    }
    for (const char* part : {"lying", "standing"}) CHECK(j[sec][part]["visible"].get<int>() > 0);
    CHECK(j[sec]["standing_share"].get<double>() >= 0.2);
    CHECK(j[sec]["standing_rim60"].contains("radius_err_mm_median"));
  }
  CHECK(j["noise_3x"]["pick_accuracy"].get<double>() > 0.5);
  // One section alone, and an unknown one refused.
  const Run only = run(kBin + "/bench-accuracy --seed 1 --quick --only single_pellet --json /tmp/bincell_acc1.json");
  REQUIRE(only.status == 0);
  const auto j1 = nlohmann::json::parse(slurp("/tmp/bincell_acc1.json"));
  CHECK(j1.contains("single_pellet"));
  CHECK_FALSE(j1.contains("realistic"));
  CHECK(run(kBin + "/bench-accuracy --seed 1 --only nonsense --json /tmp/bincell_acc2.json").status == 2);
}

TEST_CASE("rsi-bench runs both answerers, counts every cycle and writes its trace (smoke)") {
  // 400 cycles of 4 ms each for the floor and for the endpoint, a 3 ms stop injected every 100.
  const Run r = run(kBin + "/rsi-bench --cycles 400 --stall-every 100 --stall-us 3000 --trace /tmp/bincell_rsib.csv "
                           "--json /tmp/bincell_rsib.json");
  REQUIRE(r.status == 0);
  const auto j = nlohmann::json::parse(slurp("/tmp/bincell_rsib.json"));
  CHECK(j["cycles"] == 400);
  if (cell::bench::hooked()) {
    CHECK(j["allocations_after_start"] == 0);
    CHECK(j["mutex_locks_after_start"] == 0);
  } else {  // a sanitizer owns malloc: not counted, and the JSON says so
    CHECK(j["allocations_after_start"].is_null());
    CHECK(j["mutex_locks_after_start"].is_null());
  }
  // Every cycle is answered in time or counted missed (a busy test machine may take a few away).
  CHECK(j["missed"].get<int>() <= 20);
  CHECK(j["endpoint_answered"].get<int>() >= 400 + 200 - 20);  // the measured run and the warm-up
  CHECK(j["reply_latency_us"]["p50"].get<double>() > 0.0);
  CHECK(j["floor_latency_us"]["p50"].get<double>() > 0.0);
  CHECK(j["reply_latency_us"]["p50"].get<double>() <= j["reply_latency_us"]["max"].get<double>());
  CHECK(j["injected_stalls"].get<int>() >= 2);
  CHECK(j.contains("harness_send_stalls"));
  CHECK(j["harness_tx_stamped_cycles"].get<int>() >= 1);
  std::ifstream t("/tmp/bincell_rsib.csv");
  std::string line;
  REQUIRE(std::getline(t, line));
  CHECK(line.rfind("run,cycle,send_late_us,send_call_us,latency_us", 0) == 0);
  int floor_rows = 0, ours_rows = 0;
  while (std::getline(t, line)) (line.rfind("floor,", 0) == 0 ? floor_rows : ours_rows)++;
  CHECK(floor_rows == 400);
  CHECK(ours_rows == 400);
}

TEST_CASE("rsi-bench --stress counts a stop of its CPUs: the whole process stopped 40 ms is seen") {
  CHECK(run(kBin + "/rsi-bench --stress --stress-duty 0 --json /tmp/bincell_rsis.json").status == 2);
  CHECK(run(kBin + "/rsi-bench --stress --stress-duty 101 --json /tmp/bincell_rsis.json").status == 2);
  std::remove("/tmp/bincell_rsis.json");
  // 750 cycles (3 s) of each answerer; SIGSTOP stops every thread at once, as a host taking the
  // vCPUs away does: the load threads see the time pass without any thread of the guest given it.
  const std::string bin = kBin + "/rsi-bench";
  const char* argv[] = {bin.c_str(), "--cycles", "750", "--stress", "--stress-duty", "100", "--json", "/tmp/bincell_rsis.json", nullptr};
  pid_t pid = -1;
  REQUIRE(posix_spawn(&pid, bin.c_str(), nullptr, nullptr, const_cast<char* const*>(argv), environ) == 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  REQUIRE(::kill(pid, SIGSTOP) == 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(40));
  REQUIRE(::kill(pid, SIGCONT) == 0);
  int st = 0;
  REQUIRE(::waitpid(pid, &st, 0) == pid);
  REQUIRE(WIFEXITED(st));
  REQUIRE(WEXITSTATUS(st) == 0);
  const auto j = nlohmann::json::parse(slurp("/tmp/bincell_rsis.json"));
  CHECK(j["stress_duty_pct"] == 100);
  // Each window counts its own stops; the stop lands in the floor's (or, on a slow start, in ours).
  const auto& floor = j["floor_cpu_stops"];
  const auto& ours = j["cpu_stops"];
  const auto ncpu = std::max(1u, std::thread::hardware_concurrency());
  REQUIRE(floor["max_us"].size() == ncpu);
  REQUIRE(ours["max_us"].size() == ncpu);
  // SIGSTOP stops every thread at once, so the load thread that was running then sees it; one
  // that shared its core with another process at that moment (ctest -j) may not, so the check is
  // on the longest over the cores, not on each.
  double longest = 0;
  int over_1ms = 0;
  for (std::size_t i = 0; i < ncpu; ++i) {
    const double l = std::max(floor["max_us"][i].get<double>(), ours["max_us"][i].get<double>());
    CHECK(l < 2'000'000.0);
    longest = std::max(longest, l);
    over_1ms += floor["over_1ms"][i].get<int>() + ours["over_1ms"][i].get<int>();
  }
  CHECK(longest >= 30'000.0);
  CHECK(over_1ms >= 1);
}

TEST_CASE("rsi-probe in axis and cartesian mode against mock-krc in the same mode - and a tag mismatch is seen") {
  struct Case {
    std::string probe_args, krc_args;
    bool tag_matches;
  };
  const Case cases[] = {{"--mode axis", "--set rsi.mode=axis", true},
                        {"--mode cartesian", "", true},
                        {"--mode axis --set rsi.correction_tag=AKorr", "--set rsi.mode=axis", false}};
  int port = 49190;
  for (const Case& c : cases) {
    ++port;
    const std::string probe = kBin + "/rsi-probe --listen 127.0.0.1:" + std::to_string(port) + " " + c.probe_args +
                              " --duration 6.0 --json /tmp/bincell_probe_mode.json";
    FILE* p = popen((probe + " 2>/dev/null").c_str(), "r");
    REQUIRE(p);
    // The robot starts once the probe's port is bound (in this network namespace's UDP table),
    // however long a loaded machine takes to start the probe.
    char hex[8];
    std::snprintf(hex, sizeof hex, ":%04X ", port);
    bool bound = false;
    for (int i = 0; i < 3000 && !bound; ++i) {
      bound = slurp("/proc/net/udp").find(hex) != std::string::npos;
      if (!bound) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    REQUIRE(bound);
    const Run krc = run(kBin + "/mock-krc --target 127.0.0.1:" + std::to_string(port) + " --cycles 100 " + c.krc_args);
    pclose(p);
    REQUIRE(krc.status == 0);
    const auto k = nlohmann::json::parse(krc.out.substr(krc.out.find('{')));
    // Each packet is answered in time or counted late by the robot (how many are late is the
    // scheduler's: rsi-bench measures it).
    CHECK(k["answers"].get<int>() + k["late"].get<int>() == 100);
    CHECK(k["answers"].get<int>() >= 1);
    if (c.tag_matches) CHECK(k["corrections_missing"].get<int>() == 0);
    else CHECK(k["corrections_missing"].get<int>() == k["answers"].get<int>());  // <AKorr> is not <AK>
    const auto j = nlohmann::json::parse(slurp("/tmp/bincell_probe_mode.json"));
    CHECK(j["answered"].get<int>() >= k["answers"].get<int>());  // late answers were answered too
    if (c.probe_args.find("axis") != std::string::npos) {
      CHECK(j["mode"] == "axis");
      CHECK(j["correction_tag"] == (c.tag_matches ? "AK" : "AKorr"));
      CHECK(j["missing_elements"] == nlohmann::json::array());  // mock-krc sends AIPos, ASPos and RIst
    } else {
      CHECK(j["correction_tag"] == "RKorr");
    }
  }
}

TEST_CASE("rsi-probe answers an axis-only robot (mock-krc replaying a capture) and reports what is missing") {
  std::ofstream("/tmp/bincell_axis_only.txt")
      << "<Rob Type=\"KUKA\"><AIPos A1=\"10.0\" A2=\"-95.0\" A3=\"95.0\" A4=\"0.0\" A5=\"5.0\" A6=\"0.0\"/><Delay D=\"0\"/>"
         "<Tech C11=\"0.0\" C12=\"0.0\"  C13=\"0.0\"/><DiL>0</DiL><IPOC>800004</IPOC></Rob>\n";
  const std::string probe = kBin + "/rsi-probe --listen 127.0.0.1:49181 --mode axis --duration 2.5 --json /tmp/bincell_probe.json";
  FILE* p = popen((probe + " 2>/dev/null").c_str(), "r");
  REQUIRE(p);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  const Run krc = run(kBin + "/mock-krc --target 127.0.0.1:49181 --cycles 200 --replay /tmp/bincell_axis_only.txt");
  pclose(p);
  REQUIRE(krc.status == 0);
  const auto k = nlohmann::json::parse(krc.out.substr(krc.out.find('{')));
  // A few late where the host stops a vCPU for milliseconds (the simulator's own late sends no
  // longer count); zero late is rsi-bench's measurement.
  CHECK(k["answers"].get<int>() + k["late"].get<int>() == 200);
  CHECK(k["late"].get<int>() <= 10);
  const auto j = nlohmann::json::parse(slurp("/tmp/bincell_probe.json"));
  CHECK(j["answered"].get<int>() >= 190);
  CHECK(j["packets"].get<int>() == 200);
  CHECK(j["parse_errors"] == 0);
  CHECK(j["missing_elements"] == nlohmann::json::array({"RIst"}));
  CHECK(run(kBin + "/mock-krc --target 10.0.0.1:49152 --cycles 1").status == 2);  // loopback only
}

TEST_CASE("fit-radius-prior recovers a known linear prior from labelled CSV and writes a config snippet") {
  std::ofstream("/tmp/bincell_prior.csv") << "patch_size_m,radius_m\n0.020,0.0105\n0.024,0.0125\n0.030,0.0155\n0.040,0.0205\n";
  const Run r = run(kBin + "/fit-radius-prior --csv /tmp/bincell_prior.csv --out /tmp/bincell_prior.yaml");
  REQUIRE(r.status == 0);
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  CHECK(j["prior_slope"].get<double>() == Approx(0.5).margin(1e-9));
  CHECK(j["prior_intercept"].get<double>() == Approx(0.0005).margin(1e-9));
  // The snippet is a valid config overlay for the loader.
  const Run check = run(kBin + "/cell-controller --config " BINCELL_SOURCE_DIR "/config/sim.yaml --overlay /tmp/bincell_prior.yaml --check-config");
  CHECK(check.status == 0);
  std::ofstream("/tmp/bincell_prior_bad.csv") << "patch_size_m,radius_m\n0.02;0.01\n";
  CHECK(run(kBin + "/fit-radius-prior --csv /tmp/bincell_prior_bad.csv --out /tmp/x.yaml").status == 2);
}

TEST_CASE("fit-uncertainty learns the radius prior and the noise scale from a journal") {
  const std::string journal = "/tmp/bincell_fit_unc_journal.jsonl";
  {
    std::ofstream j(journal);
    for (int i = 0; i < 8; ++i) {
      const double s = 0.02 + 0.005 * i;
      j << nlohmann::json{{"success", true}, {"kind", "top_face"}, {"radius_from_image", true}, {"patch_size_m", s},
                          {"radius_m", 0.45 * s + 0.001}}.dump() << "\n";
    }
    // Corrections that held, drawn with twice the predicted standard deviation.
    std::mt19937 g(9);
    std::normal_distribution<double> n(0, 1);
    const double sd[3] = {0.0009, 0.0009, 0.0005};
    for (int i = 0; i < 400; ++i) {
      nlohmann::json cov = {sd[0] * sd[0], 0, 0, 0, sd[1] * sd[1], 0, 0, 0, sd[2] * sd[2]};
      j << nlohmann::json{{"success", true}, {"kind", "cylinder"}, {"radius_m", 0.012},
                          {"uncertainty", {{"centroid_cov_m2", cov}, {"level", 0.95}}},
                          {"success_offset_m", {2 * sd[0] * n(g), 2 * sd[1] * n(g), 2 * sd[2] * n(g)}}}.dump() << "\n";
    }
    j << "{\"success\": tru";  // torn by a crash
  }
  const Run r = run(kBin + "/fit-uncertainty --journal " + journal + " --out /tmp/bincell_fit_unc.yaml --json /tmp/bincell_fit_unc.json");
  REQUIRE(r.status == 0);
  const auto j = nlohmann::json::parse(slurp("/tmp/bincell_fit_unc.json"));
  CHECK(j["unreadable_lines"] == 1);
  CHECK(j["radius_prior"]["samples"] == 8);
  CHECK(j["radius_prior"]["slope"].get<double>() == Approx(0.45).margin(1e-9));
  CHECK(j["radius_prior"]["intercept_m"].get<double>() == Approx(0.001).margin(1e-9));
  CHECK(j["noise_model"]["picks"] == 400);
  CHECK(j["noise_model"]["sigma_scale"].get<double>() == Approx(2.0).epsilon(0.1));
  // The snippet is a valid config: the strict loader accepts it and reads the new values.
  CHECK(run(kBin + "/cell-controller --config " BINCELL_SOURCE_DIR "/config/sim.yaml --overlay /tmp/bincell_fit_unc.yaml --check-config").status == 0);
  const cell::CellConfig c = cell::loadConfig(BINCELL_SOURCE_DIR "/config/sim.yaml", {}, {"/tmp/bincell_fit_unc.yaml"});
  CHECK(c.perception.top_face.prior_slope == Approx(0.45).margin(1e-5));
  CHECK(c.perception.uncertainty.scanner_translation_sigma_m == Approx(0.001).epsilon(0.1));
  // A missing journal is a clear error.
  CHECK(run(kBin + "/fit-uncertainty --journal /tmp/bincell_no_journal.jsonl --out /tmp/x.yaml").status == 2);
}

TEST_CASE("Plot ticks are round and cover the data, over seeded random ranges") {
  cell::Rng rng(11);
  for (int trial = 0; trial < 2000; ++trial) {
    const double mag = std::pow(10.0, rng.uniform(-4, 5));
    const double lo = rng.uniform(-1, 1) * mag, hi = lo + rng.uniform(1e-3, 10) * mag;
    const auto t = cell::io::niceTicks(lo, hi, 5);
    INFO(lo << " .. " << hi);
    REQUIRE(t.size() >= 3);
    CHECK(t.size() <= 12);
    CHECK(t.front() <= lo + 1e-12 * mag);
    CHECK(t.back() >= hi - 1e-12 * mag);
    const double step = t[1] - t[0];
    // 1, 2, 2.5 or 5 times a power of ten, and every tick a whole multiple of it.
    const double m = step / std::pow(10.0, std::floor(std::log10(step) + 1e-9));
    CHECK((std::abs(m - 1) < 1e-6 || std::abs(m - 2) < 1e-6 || std::abs(m - 2.5) < 1e-6 || std::abs(m - 5) < 1e-6 || std::abs(m - 10) < 1e-6));
    for (std::size_t i = 1; i < t.size(); ++i) CHECK(t[i] - t[i - 1] == Approx(step).epsilon(1e-6));
    CHECK(std::abs(t[0] / step - std::round(t[0] / step)) < 1e-6);
  }
}

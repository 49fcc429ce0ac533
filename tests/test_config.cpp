#include <catch2/catch.hpp>
#include <cstdio>
#include <fstream>
#include <string>

#include "controller/config_loader.h"

namespace {
std::string writeTemp(const std::string& name, const std::string& text) {
  const std::string path = std::string("/tmp/bincell_test_") + name + ".yaml";
  std::ofstream(path) << text;
  return path;
}

std::string errorOf(const std::string& file, const std::vector<std::string>& sets = {}) {
  try {
    cell::loadConfig(file, sets);
  } catch (const cell::ConfigError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("The embedded sim.yaml and the shipped configs load") {
  const cell::CellConfig emb = cell::loadConfig("", {});
  CHECK(emb.scanner.points_per_profile == 1280);
  CHECK(emb.sim.mix == "mixed");
  const cell::CellConfig sim = cell::loadConfig(BINCELL_SOURCE_DIR "/config/sim.yaml", {});
  CHECK(sim.camera.intrinsics.k.width == 2448);
  const cell::CellConfig real = cell::loadConfig(BINCELL_SOURCE_DIR "/config/cell.yaml", {});
  CHECK(real.camera.backend == cell::CameraBackend::Aravis);
}

TEST_CASE("Unknown key names the key path / file and line") {
  const auto f = writeTemp("unknown", "sim:\n  seed: 3\n  objcts: 5\n");
  const std::string e = errorOf(f);
  CHECK_THAT(e, Catch::Contains(f + ":3:"));
  CHECK_THAT(e, Catch::Contains("sim.objcts"));
  CHECK_THAT(e, Catch::Contains("unknown key"));
  CHECK_THAT(e, Catch::Contains("objects"));  // lists the known keys
}

TEST_CASE("Wrong type names the key and line") {
  const auto f = writeTemp("type", "scanner:\n  rate_hz: fast\n");
  const std::string e = errorOf(f);
  CHECK_THAT(e, Catch::Contains(f + ":2:"));
  CHECK_THAT(e, Catch::Contains("scanner.rate_hz"));
  CHECK_THAT(e, Catch::Contains("expected a number"));
  const auto g = writeTemp("type2", "bin:\n  inner_size_m: [0.6]\n");
  CHECK_THAT(errorOf(g), Catch::Contains("bin.inner_size_m") && Catch::Contains("sequence of 2"));
  const auto h = writeTemp("type3", "sim:\n  objects: 2.5\n");
  CHECK_THAT(errorOf(h), Catch::Contains("sim.objects") && Catch::Contains("integer"));
}

TEST_CASE("Out of range names the key / line and allowed range") {
  const auto f = writeTemp("range", "logging:\n  level: info\nsim:\n  objects: 500\n");
  const std::string e = errorOf(f);
  CHECK_THAT(e, Catch::Contains(f + ":4:"));
  CHECK_THAT(e, Catch::Contains("sim.objects"));
  CHECK_THAT(e, Catch::Contains("[0, 200]"));
  const auto g = writeTemp("choice", "sim:\n  mix: marbles\n");
  CHECK_THAT(errorOf(g), Catch::Contains("sim.mix") && Catch::Contains("pellets, general, mixed"));
}

TEST_CASE("Missing required key names the key and the line of its parent") {
  // cell.yaml requires the robot address of the real cell; strip it and expect the error.
  std::ifstream in(BINCELL_SOURCE_DIR "/config/cell.yaml");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto pos = text.find("  address: 192.168.10.20");
  REQUIRE(pos != std::string::npos);
  text.erase(pos, text.find('\n', pos) - pos);
  const auto f = writeTemp("missing", text);
  const std::string e = errorOf(f);
  CHECK_THAT(e, Catch::Contains("camera.address"));
  CHECK_THAT(e, Catch::Contains("missing required key"));
  CHECK_THAT(e, Catch::Contains(f + ":"));
}

TEST_CASE("Overrides with --set / and bad --set arguments") {
  const cell::CellConfig c = cell::loadConfig("", {"sim.objects=7", "sim.lockstep=true"});
  CHECK(c.sim.objects == 7);
  CHECK(c.sim.lockstep);
  CHECK_THAT(errorOf("", {"sim.objects"}), Catch::Contains("expected key.path=value"));
  const std::string unknown = errorOf("", {"sim.nonsense=1"});
  CHECK_THAT(unknown, Catch::Contains("--set sim.nonsense=1") && Catch::Contains("unknown key"));
  const std::string range = errorOf("", {"sim.objects=-1"});
  CHECK_THAT(range, Catch::Contains("--set sim.objects=-1") && Catch::Contains("[0, 200]"));
  CHECK_THAT(errorOf("", {"sim.seed=[1"}), Catch::Contains("--set sim.seed=[1"));
  CHECK_THAT(errorOf("", {"sim.objects.deep=1"}), Catch::Contains("not a map"));
}

TEST_CASE("YAML syntax errors and cross-key checks name the file") {
  const auto f = writeTemp("syntax", "sim:\n  seed: [1, 2\n");
  CHECK_THAT(errorOf(f), Catch::Contains(f + ":") && Catch::Contains("YAML syntax"));
  const auto g = writeTemp("cross", "scanner:\n  z_min_m: 0.9\n  z_max_m: 0.5\n");
  CHECK_THAT(errorOf(g), Catch::Contains(g) && Catch::Contains("scanner.z_min_m"));
  CHECK_THAT(errorOf("/nonexistent/cell.yaml"), Catch::Contains("cannot open"));
}

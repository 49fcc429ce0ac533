#include <catch2/catch.hpp>
#include <cstdio>
#include <fstream>
#include <string>

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <random>
#include <cmath>

#include "controller/config_loader.h"

namespace {
std::string writeRaw(const std::string& name, const std::string& text) {
  const std::string path = std::string("/tmp/bincell_test_") + name + ".yaml";
  std::ofstream(path) << text;
  return path;
}

/// A fragment of the simulated cell: the code's defaults are a real cell, whose sensors need
/// addresses; the simulated backends are appended (after the lines the tests point at).
std::string writeTemp(const std::string& name, const std::string& text) {
  const bool has_sections = text.find("camera:") != std::string::npos || text.find("scanner:") != std::string::npos;
  return writeRaw(name, text.empty() || text[0] == '#' || text[0] == '-' || has_sections
                            ? text
                            : text + "camera:\n  backend: sim\nscanner:\n  backend: sim\n");
}

std::string errorOf(const std::string& file, const std::vector<std::string>& sets = {},
                    const std::vector<std::string>& overlays = {}) {
  try {
    cell::loadConfig(file, sets, overlays);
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
  const auto f = writeTemp("type", "camera:\n  backend: sim\nscanner:\n  backend: sim\n  rate_hz: fast\n");
  const std::string e = errorOf(f);
  CHECK_THAT(e, Catch::Contains(f + ":5:"));
  CHECK_THAT(e, Catch::Contains("scanner.rate_hz"));
  CHECK_THAT(e, Catch::Contains("expected a number"));
  const auto g = writeTemp("type2", "bin:\n  inner_size_m: [0.6]\n");
  CHECK_THAT(errorOf(g), Catch::Contains("bin.inner_size_m") && Catch::Contains("sequence of 2"));
  const auto h = writeTemp("type3", "sim:\n  objects: 2.5\n");
  CHECK_THAT(errorOf(h), Catch::Contains("sim.objects") && Catch::Contains("expected an integer"));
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
  const auto g = writeTemp("cross", "camera:\n  backend: sim\nscanner:\n  backend: sim\n  z_min_m: 0.9\n  z_max_m: 0.5\n");
  CHECK_THAT(errorOf(g), Catch::Contains(g) && Catch::Contains("scanner.z_min_m"));
  CHECK_THAT(errorOf("/nonexistent/cell.yaml"), Catch::Contains("no such file"));
}

namespace {
/// Every leaf (scalar or sequence of scalars) of a YAML tree, by key path.
void leaves(const YAML::Node& n, const std::string& path, std::vector<std::pair<std::string, YAML::Node>>& out) {
  if (n.IsMap()) {
    for (const auto& kv : n) leaves(kv.second, path.empty() ? kv.first.as<std::string>() : path + "." + kv.first.as<std::string>(), out);
  } else {
    out.emplace_back(path, n);
  }
}

YAML::Node at(const YAML::Node& root, const std::string& path) {
  YAML::Node n = YAML::Clone(root);
  std::size_t start = 0;
  while (start <= path.size()) {
    const std::size_t dot = path.find('.', start);
    const std::string k = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (!n.IsMap() || !n[k]) return YAML::Node();
    n = n[k];
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return n;
}

bool sameScalar(const std::string& a, const std::string& b) {
  if (a == b) return true;
  char* ea = nullptr;
  char* eb = nullptr;
  const double x = std::strtod(a.c_str(), &ea), y = std::strtod(b.c_str(), &eb);
  return !a.empty() && !b.empty() && *ea == 0 && *eb == 0 && std::abs(x - y) <= 1e-9 * std::max(1.0, std::abs(x));
}
}  // namespace

TEST_CASE("config/cell.yaml shows the code's defaults: every key not marked REQUIRED has the value a missing key gets") {
  const std::string path = BINCELL_SOURCE_DIR "/config/cell.yaml";
  std::vector<std::string> lines;
  {
    std::ifstream in(path);
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  const YAML::Node shown = YAML::LoadFile(path);
  const YAML::Node defaults = YAML::Load(cell::dumpConfig(cell::CellConfig{}));
  std::vector<std::pair<std::string, YAML::Node>> all;
  leaves(shown, "", all);
  REQUIRE(all.size() > 150);
  int compared = 0;
  for (const auto& [key, node] : all) {
    const int line = node.Mark().line;
    if (line >= 0 && static_cast<std::size_t>(line) < lines.size() && lines[static_cast<std::size_t>(line)].find("REQUIRED") != std::string::npos)
      continue;
    const YAML::Node d = at(defaults, key);
    INFO(key << " (cell.yaml line " << line + 1 << ")");
    REQUIRE(d);
    if (node.IsSequence()) {
      REQUIRE(d.IsSequence());
      REQUIRE(d.size() == node.size());
      for (std::size_t i = 0; i < node.size(); ++i)
        if (node[i].IsScalar()) CHECK(sameScalar(node[i].Scalar(), d[i].Scalar()));
    } else if (node.IsScalar()) {
      CHECK(sameScalar(node.Scalar(), d.Scalar()));
    }
    ++compared;
  }
  CHECK(compared > 150);
}

TEST_CASE("The code's defaults are a real cell: a config without sensor addresses is refused, the sim needs backend: sim") {
  cell::CellConfig d;
  CHECK(d.camera.backend == cell::CameraBackend::Aravis);
  CHECK(d.scanner.backend == cell::ScannerBackend::ScanControl);
  CHECK(d.controller.control_socket == "/run/bincell/control.sock");
  CHECK(d.telemetry.lcm_url.rfind("udpm://", 0) == 0);
  // A partial real-cell config (only the robot's address) is refused, naming the missing key.
  const std::string partial = writeRaw("partial", "rsi:\n  robot_address: 192.168.10.11\n");
  CHECK_THAT(errorOf(partial), Catch::Contains("camera.address") || Catch::Contains("scanner.address"));
}

TEST_CASE("A directory, an empty file or one with only comments is not a config") {
  CHECK_THAT(errorOf("/tmp"), Catch::Contains("is a directory"));
  CHECK_THAT(errorOf(writeTemp("empty", "")), Catch::Contains("empty"));
  CHECK_THAT(errorOf(writeTemp("comments", "# nothing here\n\n")), Catch::Contains("no configuration"));
  CHECK_THAT(errorOf("/nonexistent/bincell.yaml"), Catch::Contains("no such file"));
  CHECK_THAT(errorOf(writeTemp("list", "- 1\n- 2\n")), Catch::Contains("top level must be a map"));
}

TEST_CASE("The loader (cell-controller --check-config) refuses what would fail only at run time") {
  const std::string sim = BINCELL_SOURCE_DIR "/config/sim.yaml";
  struct Case {
    std::string set, expect;
  };
  const Case cases[] = {
      {"rsi.cycle_ms=7", "rsi.cycle_ms"},
      {"rsi.listen_address=foo", "not a numeric IPv4"},
      {"rsi.robot_address=robot.local", "rsi.robot_address"},
      {"rsi.link_timeout_ms=8", "three cycles"},
      {"bin.T_B_bin.xyz_m=[5,0,0]", "bin"},
      {"controller.place_pose.xyz_m=[2.5,0,0.4]", "controller.place_pose"},
      {"camera.view_pose.xyz_m=[0.65,0.1,1.6]", "camera.view_pose"},
      {"scan.flange_height_m=2.5", "scan sweep"},
  };
  for (const auto& c : cases) {
    INFO(c.set);
    CHECK_THAT(errorOf(sim, {c.set}), Catch::Contains(c.expect));
  }
  // A real cell's sensor addresses are numeric too.
  CHECK_THAT(errorOf(BINCELL_SOURCE_DIR "/config/cell.yaml", {"camera.address=cam.local"}), Catch::Contains("camera.address"));
  CHECK(errorOf(sim).empty());
}

TEST_CASE("A key given twice is an error, an unknown key gets a suggestion") {
  const auto dup = writeTemp("dup", "sim:\n  objects: 5\n  objects: 7\n");
  CHECK_THAT(errorOf(dup), Catch::Contains("duplicate key") && Catch::Contains("sim.objects") && Catch::Contains(dup + ":3"));
  const auto typo = writeTemp("typo", "rsi:\n  cylce_ms: 4\n");
  CHECK_THAT(errorOf(typo), Catch::Contains("did you mean 'cycle_ms'"));
  const auto far = writeTemp("far", "rsi:\n  zzzzzzzz: 4\n");
  CHECK_THAT(errorOf(far), !Catch::Contains("did you mean"));
}

TEST_CASE("Overlays merge over the config key by key, their errors name the overlay's line") {
  const std::string sim = BINCELL_SOURCE_DIR "/config/sim.yaml";
  const auto ov = writeRaw("overlay", "sim:\n  objects: 7\nperception:\n  top_face:\n    prior_slope: 0.41\n");
  const cell::CellConfig c = cell::loadConfig(sim, {}, {ov});
  CHECK(c.sim.objects == 7);
  CHECK(c.perception.top_face.prior_slope == Approx(0.41));
  CHECK(c.sim.mix == cell::loadConfig(sim, {}).sim.mix);  // the rest of sim: kept
  // --set goes over the overlays.
  CHECK(cell::loadConfig(sim, {"sim.objects=9"}, {ov}).sim.objects == 9);
  const auto bad = writeRaw("overlay_bad", "sim:\n  objects: 900\n");
  CHECK_THAT(errorOf(sim, {}, {bad}), Catch::Contains(bad + ":2:") && Catch::Contains("sim.objects"));
  const auto dup = writeRaw("overlay_dup", "sim:\n  seed: 1\n  seed: 2\n");
  CHECK_THAT(errorOf(sim, {}, {dup}), Catch::Contains("duplicate key"));
}

TEST_CASE("Mutated configs, seeded: the loader loads or refuses with a ConfigError naming the file, never anything else") {
  std::vector<std::string> lines;
  {
    std::ifstream in(BINCELL_SOURCE_DIR "/config/sim.yaml");
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  REQUIRE(lines.size() > 50);
  const char* tokens[] = {"abc", "-1", "1e309", "[]", "{}", "\"\"", "nan", ".inf", "[1, 2", "{a: 1}", "- x", "~", "0x10", "true",
                          "!!binary aGVsbG8=", "&a 1", "*a", "'", "\t", "100000000000000000000", "[0.1, 0.2, 0.3, 0.4]"};
  std::mt19937_64 rng(20261220);
  auto pick = [&](std::size_t n) { return static_cast<std::size_t>(rng() % n); };
  const std::string path = "/tmp/bincell_test_mutant_" + std::to_string(::getpid()) + ".yaml";
  int loaded = 0, refused = 0;
  for (int trial = 0; trial < 600; ++trial) {
    std::vector<std::string> m = lines;
    const int edits = 1 + static_cast<int>(pick(3));
    for (int e = 0; e < edits; ++e) {
      const std::size_t i = pick(m.size());
      switch (pick(7)) {
        case 0: m.erase(m.begin() + static_cast<long>(i)); break;                                     // a line lost
        case 1: m.insert(m.begin() + static_cast<long>(i), m[i]); break;                              // a line twice
        case 2: {                                                                                      // a value replaced
          const auto colon = m[i].find(':');
          if (colon != std::string::npos) m[i] = m[i].substr(0, colon + 1) + " " + tokens[pick(std::size(tokens))];
          break;
        }
        case 3: m[i] = (pick(2) ? "  " : "") + m[i]; break;                                         // indentation off
        case 4: m[i] = m[i].substr(0, pick(m[i].size() + 1)); break;                                  // a line cut
        case 5: m.resize(pick(m.size()) + 1); break;                                                  // the file cut
        default: m[i] += std::string(1, static_cast<char>(1 + pick(126)));                            // a stray byte
      }
      if (m.empty()) m.push_back("");
    }
    {
      std::ofstream out(path, std::ios::trunc);
      for (const auto& l : m) out << l << "\n";
    }
    try {
      cell::loadConfig(path, {});
      ++loaded;
    } catch (const cell::ConfigError& e) {
      ++refused;
      INFO(e.what());
      CHECK_THAT(e.what(), Catch::StartsWith(path));
    } catch (const std::exception& e) {
      FAIL("trial " << trial << ": not a ConfigError: " << e.what());
    }
  }
  CHECK(refused > 100);  // the mutations do break things
  CHECK(loaded > 10);    // and some are harmless (a comment cut, a key given its default)
}

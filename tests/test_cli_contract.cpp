// The command-line contract of every program in build/bin, run as a user would run it:
// no arguments, --help, --version, an unknown flag, a non-numeric and an out-of-range number,
// a missing file, a directory, an empty file, an output that cannot be written. Each ends with
// 0 (help, version) or 2 and exactly one line on stderr naming the problem; never an abort
// (134), a crash or a silent 0.
#include <dirent.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {
const std::string kBin = BINCELL_BIN_DIR;
const std::string kSim = BINCELL_SOURCE_DIR "/config/sim.yaml";

struct Program {
  std::string name;
  std::string numeric;   ///< a numeric option ("" when the program has none)
  std::string negative;  ///< a count that must not be negative ("" when none)
  std::string output;    ///< an output option ("" when none)
  std::string needs;     ///< what the output case must give besides the output (required options)
  bool output_is_folder = false;
};

// Every program the build makes (test_* aside); the test below fails on one that is not here.
const std::vector<Program> kPrograms = {
    {"cell-controller", "--seed", "--seed", "--summary", "--config " + kSim},
    {"cellctl", "", "", "", ""},
    {"cell-sim-scene", "--seed", "--objects", "--out", "", true},
    {"cell-perceive", "", "", "--png", "--cloud /etc/hostname --json -"},
    {"cell-monitor", "--timeout", "--timeout", "--json", "--once"},
    {"cell-replay", "", "", "--json", "/etc/hostname"},
    {"cell-snapshot", "--timeout", "--timeout", "--out", "", true},
    {"bench-accuracy", "--seed", "--seed", "--json", ""},
    {"bench-fit", "--reps", "--reps", "--json", ""},
    {"bench-pipeline", "--runs", "--runs", "--json", ""},
    {"bench-cell", "--runs", "--objects", "--json", ""},
    {"bench-uncertainty", "--scans", "--objects", "--json", ""},
    {"bench-drivers", "--frames", "--profiles", "--json", ""},
    {"rsi-bench", "--cycles", "--cycles", "--json", ""},
    {"rsi-probe", "--duration", "--duration", "--json", ""},
    {"mock-krc", "--cycles", "--cycles", "--json", ""},
    {"camera-probe", "--frames", "--frames", "--json", ""},
    {"fit-radius-prior", "--sim", "--sim", "--out", ""},
    {"fit-uncertainty", "", "", "--out", "--journal /etc/hostname"},
    {"cell-calibrate", "--tolerance-mm", "--tolerance-mm", "--out", "laser --config " + kSim},
    {"bench-calibration", "--reps", "--reps", "--json", ""},
    {"cell-hmi", "", "", "--port-file", "--config " + kSim},
    {"bench-hmi", "--cells", "--cells", "--json", ""},
};

struct Run {
  int status = -1;  ///< exit status, or 128 + signal
  std::string out, err;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

Run run(const std::string& program, const std::string& args) {
  const std::string base = "/tmp/bincell_cli_" + std::to_string(::getpid());
  // Bounded: a program that would start working instead of refusing is stopped after 60 s
  // (and fails the test); stdin is empty so nothing waits for input.
  const std::string cmd = "timeout -s KILL 60 " + kBin + "/" + program + " " + args + " </dev/null >" + base + ".out 2>" + base + ".err";
  const int st = std::system(cmd.c_str());
  Run r;
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  r.out = slurp(base + ".out");
  r.err = slurp(base + ".err");
  return r;
}

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n' ? 1 : 0;
  return n + (!s.empty() && s.back() != '\n' ? 1 : 0);
}

/// Exit 2 and one line on stderr that contains every one of `names`.
void refused(const std::string& program, const std::string& args, const std::vector<std::string>& names) {
  const Run r = run(program, args);
  INFO(program << " " << args << "\n  exit " << r.status << "\n  stderr: " << r.err << "  stdout: " << r.out.substr(0, 300));
  CHECK(r.status == 2);
  CHECK(lines(r.err) == 1);
  for (const auto& n : names) CHECK_THAT(r.err, Catch::Contains(n));
  CHECK_THAT(r.err, Catch::StartsWith(program + ": "));
}
}  // namespace

TEST_CASE("Every program in the build is in the contract's table") {
  std::set<std::string> table;
  for (const auto& p : kPrograms) table.insert(p.name);
  DIR* d = ::opendir(kBin.c_str());
  REQUIRE(d);
  int seen = 0;
  while (const dirent* e = ::readdir(d)) {
    const std::string n = e->d_name;
    struct stat st {};
    if (n[0] == '.' || n.rfind("test_", 0) == 0 || ::stat((kBin + "/" + n).c_str(), &st) != 0 || !S_ISREG(st.st_mode) ||
        !(st.st_mode & S_IXUSR))
      continue;
    INFO(n);
    CHECK(table.count(n) == 1);
    ++seen;
  }
  ::closedir(d);
  CHECK(seen >= 17);  // camera-probe and bench-drivers only with Aravis
}

TEST_CASE("Help and version: --help and --version exit 0, the text on stdout") {
  for (const auto& p : kPrograms) {
    if (::access((kBin + "/" + p.name).c_str(), X_OK) != 0) continue;
    const Run h = run(p.name, "--help");
    INFO(p.name << " --help: " << h.err);
    CHECK(h.status == 0);
    CHECK_THAT(h.out, Catch::Contains("Usage: " + p.name));
    CHECK_THAT(h.out, Catch::Contains("--version"));
    CHECK(h.err.empty());
    const Run v = run(p.name, "--version");
    CHECK(v.status == 0);
    CHECK_THAT(v.out, Catch::StartsWith(p.name + " (bincell) "));
  }
}

TEST_CASE("Bad command lines: exit 2, one line naming the problem") {
  const std::string empty = "/tmp/bincell_cli_empty_" + std::to_string(::getpid()) + ".yaml";
  std::ofstream(empty).close();
  for (const auto& p : kPrograms) {
    if (::access((kBin + "/" + p.name).c_str(), X_OK) != 0) continue;
    refused(p.name, "", {"no arguments"});
    refused(p.name, "--no-such-flag", {"--no-such-flag"});
    refused(p.name, "--confg " + kSim, {"--confg", "did you mean --config"});
    refused(p.name, "--config /nonexistent/cell.yaml", {"--config", "/nonexistent/cell.yaml", "no such file"});
    refused(p.name, "--config /tmp", {"--config", "/tmp", "directory"});
    refused(p.name, "--config " + empty, {"--config", empty, "empty"});
    refused(p.name, "--set", {"--set"});  // a value is missing
    if (!p.numeric.empty()) {
      refused(p.name, p.numeric + " abc", {p.numeric, "'abc'", "not"});
      refused(p.name, p.numeric + " 5x", {p.numeric, "'5x'"});
    }
    if (!p.negative.empty()) refused(p.name, p.negative + " -5", {p.negative, "-5"});
    if (!p.output.empty()) {
      // An output file in a folder that does not exist (a folder output would be created
      // there), and outputs under a regular file, which nobody can make.
      const bool folder = p.output_is_folder;
      if (!folder) refused(p.name, p.needs + " " + p.output + " /nonexistent/dir/out", {p.output, "/nonexistent/dir/out"});
      refused(p.name, p.needs + " " + p.output + " /etc/hostname/out", {p.output, "/etc/hostname/out"});
      refused(p.name, p.needs + " " + p.output + " /dev/null/sub/out", {p.output, "/dev/null/sub/out"});
    }
  }
}

TEST_CASE("Inputs a program reads: missing, a directory, empty - refused before any work") {
  const std::string empty = "/tmp/bincell_cli_empty_" + std::to_string(::getpid()) + ".bin";
  std::ofstream(empty).close();
  struct Input {
    std::string program, option, rest;
  };
  const Input inputs[] = {
      {"cell-perceive", "--cloud", "--json -"},
      {"cell-perceive", "--image", "--cloud /etc/hostname --json -"},
      {"cell-replay", "", ""},
      {"cell-snapshot", "--log", "--out /tmp/bincell_cli_snap"},
      {"fit-uncertainty", "--journal", "--out /tmp/bincell_cli_fu.yaml"},
      {"fit-radius-prior", "--csv", "--out /tmp/bincell_cli_frp.yaml"},
      {"mock-krc", "--replay", ""},
      {"cell-controller", "--overlay", "--config " + kSim},
  };
  for (const auto& in : inputs) {
    const std::string opt = in.option.empty() ? "" : in.option + " ";
    refused(in.program, opt + "/nonexistent/file " + in.rest, {"/nonexistent/file", "no such file"});
    refused(in.program, opt + "/tmp " + in.rest, {"/tmp", "directory"});
    refused(in.program, opt + empty + " " + in.rest, {empty, "empty"});
  }
}

TEST_CASE("Values a program checks after parsing: addresses, choices, exclusive options") {
  refused("mock-krc", "--target localhost:49152", {"--target", "localhost", "IPv4"});
  refused("mock-krc", "--target 127.0.0.1:70000", {"--target", "70000"});
  refused("mock-krc", "--cycle-ms 7", {"--cycle-ms"});
  refused("rsi-probe", "--listen 127.0.0.1 --json /tmp/bincell_cli_rp.json", {"--listen", "ADDRESS:PORT"});
  refused("rsi-probe", "--robot robot.local --json /tmp/bincell_cli_rp.json", {"--robot", "robot.local"});
  refused("bench-cell", "--mix bottles --json /tmp/bincell_cli_bc.json", {"--mix", "bottles"});
  refused("bench-accuracy", "--only nothing --json /tmp/bincell_cli_ba.json", {"--only", "nothing"});
  refused("cell-snapshot", "--lcm-url memq:// --log /etc/hostname --out /tmp/bincell_cli_snap", {"--lcm-url", "--log"});
  refused("cellctl", "frobnicate", {"frobnicate"});
  refused("cellctl", "status", {"--socket", "--config"});
  refused("cell-controller", "--config " + kSim + " --set rsi.cycle_ms=7 --check-config", {"rsi.cycle_ms"});
  refused("cell-perceive", "--cloud /etc/hostname --json - --png /tmp/bincell_cli.png", {"--image"});
  refused("cell-hmi", "--config " + kSim + " --listen 0.0.0.0:8480", {"0.0.0.0", "hmi.token_sha256"});
  refused("cell-hmi", "--config " + kSim + " --listen 127.0.0.1", {"ADDR:PORT"});
  refused("cell-hmi", "--config " + kSim + " --set hmi.token_sha256=abc --listen 0.0.0.0:8480", {"hmi.token_sha256", "64 hex"});
  refused("cell-hmi", "--config " + kSim, {"memq://", "in-process"});
}

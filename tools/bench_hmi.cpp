// bench-hmi: cell-hmi's CPU and memory while it follows cells at the controller's full telemetry
// rate, with one page streaming. The telemetry is a recorded run of the simulated cell in real
// time (an LCM log; recorded here with --record, or given with --log), played back at its own
// speed to every cell through LCM's file provider, so nothing goes over any network. The page is
// played by a client in this process on 127.0.0.1: it reads the event stream and fetches each
// new picture, as the browser does. Prints JSON.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "common/cli.h"
#include "io/output_path.h"

namespace {

std::string g_bin;
std::vector<std::string> g_extra;  ///< --overlay and --set passed on to the programs started

std::vector<std::string> with(std::vector<std::string> args) {
  args.insert(args.begin() + 3, g_extra.begin(), g_extra.end());  // after "PROGRAM --config FILE"
  return args;
}

pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  if (pid < 0) throw std::runtime_error("fork failed");
  return pid;
}

double cpuSeconds(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const auto p = s.rfind(')');
  if (p == std::string::npos) return 0;
  std::istringstream in(s.substr(p + 2));
  std::string x;
  long long ut = 0, st = 0;
  for (int i = 0; i < 13 && in >> x; ++i) {
    if (i == 11) ut = std::stoll(x);
    if (i == 12) st = std::stoll(x);
  }
  return static_cast<double>(ut + st) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

double peakRssMb(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(f, line);)
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return 0;
}

int connectLocal(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

/// GET `path`; the body's size (-1 on failure).
long fetch(int port, const std::string& path) {
  const int fd = connectLocal(port);
  if (fd < 0) return -1;
  const std::string req = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
  (void)!::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  long n = 0;
  char buf[16384];
  pollfd p{fd, POLLIN, 0};
  while (::poll(&p, 1, 5000) > 0) {
    const ssize_t k = ::read(fd, buf, sizeof buf);
    if (k <= 0) break;
    n += k;
  }
  ::close(fd);
  return n;
}

struct Result {
  double cpu_percent = 0, rss_mb = 0, duration_s = 0;
  long events = 0, pictures = 0, bytes = 0;
};

/// One cell-hmi following `cells` cells that all play `log`, for `seconds`, with one page.
Result measure(const std::string& config, const std::string& log, int cells, double seconds, const std::string& dir) {
  const std::string overlay = dir + "/cells-" + std::to_string(cells) + ".yaml", port_file = dir + "/port-" + std::to_string(cells);
  {
    std::ofstream o(overlay);
    o << "hmi:\n  cells:\n";
    for (int i = 0; i < cells; ++i)
      o << "    - {name: cell" << i + 1 << ", lcm_url: \"file://" << log << "?speed=1\", control_socket: " << dir << "/none.sock}\n";
  }
  std::filesystem::remove(port_file);
  const pid_t hmi = spawn(with({g_bin + "/cell-hmi", "--config", config, "--overlay", overlay, "--listen", "127.0.0.1:0", "--port-file", port_file}),
                          dir + "/cell-hmi-" + std::to_string(cells) + ".log");
  int port = 0;
  for (int i = 0; i < 100 && port == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::ifstream f(port_file);
    f >> port;
  }
  if (port == 0) {
    ::kill(hmi, SIGTERM);
    ::waitpid(hmi, nullptr, 0);
    throw std::runtime_error("cell-hmi did not start (see " + dir + ")");
  }
  Result r;
  const double cpu0 = cpuSeconds(hmi);
  const auto t0 = std::chrono::steady_clock::now();
  const int fd = connectLocal(port);
  const std::string req = "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  (void)!::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  std::string pending;
  std::vector<long> view(static_cast<std::size_t>(cells), -1), cloud(static_cast<std::size_t>(cells), -1);
  char buf[65536];
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < seconds) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 200) <= 0) continue;
    const ssize_t k = ::read(fd, buf, sizeof buf);
    if (k <= 0) break;
    r.bytes += k;
    pending.append(buf, static_cast<std::size_t>(k));
    for (std::size_t e; (e = pending.find("\n\n")) != std::string::npos;) {
      const std::string ev = pending.substr(0, e);
      pending.erase(0, e + 2);
      const auto d = ev.find("data: ");
      if (d == std::string::npos) continue;
      ++r.events;
      const auto j = nlohmann::json::parse(ev.substr(d + 6), nullptr, false);
      if (j.is_discarded()) continue;
      for (int i = 0; i < cells && i < static_cast<int>(j["cells"].size()); ++i) {
        const auto& c = j["cells"][static_cast<std::size_t>(i)];
        const auto u = static_cast<std::size_t>(i);
        if (c.value("has_view", false) && c.value("view_version", 0L) != view[u]) {
          view[u] = c.value("view_version", 0L);
          r.pictures += fetch(port, "/api/picture?which=camera&cell=" + std::to_string(i)) > 0;
        }
        if (c.value("has_cloud", false) && c.value("cloud_version", 0L) != cloud[u]) {
          cloud[u] = c.value("cloud_version", 0L);
          r.pictures += fetch(port, "/api/picture?which=top&cell=" + std::to_string(i)) > 0;
        }
      }
    }
  }
  ::close(fd);
  r.duration_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu_percent = 100.0 * (cpuSeconds(hmi) - cpu0) / r.duration_s;
  r.rss_mb = peakRssMb(hmi);
  ::kill(hmi, SIGTERM);
  ::waitpid(hmi, nullptr, 0);
  return r;
}

int toolMain(int argc, char** argv) {
  using namespace cell;
  cli::Command cmd("bench-hmi",
                   "cell-hmi's CPU and memory following 1 and N cells at the controller's telemetry rate (a recorded real-time run "
                   "played back through LCM's file provider), with one page streaming; prints JSON.");
  std::string json_out, log, work = "/tmp/bincell-bench-hmi";
  int cells = 10, objects = 8;
  double seconds = 0;
  cmd.withConfig();
  cmd.path("--json", json_out, "write the figures here", cli::PathKind::Output, cli::Need::Required);
  cmd.path("--log", log, "an LCM log of a cell's telemetry (default: record a real-time simulated run of --objects)", cli::PathKind::Input);
  cmd.option("--cells", cells, "the most cells followed at once", {1, 64});
  cmd.option("--objects", objects, "objects in the recorded run", {1, 40});
  cmd.option("--seconds", seconds, "measure this long (default: the log's length)", {0, 3600, false});
  cmd.path("--work", work, "scratch folder", cli::PathKind::OutputDir);
  cmd.parse(argc, argv);
  g_bin = std::filesystem::canonical("/proc/self/exe").parent_path().string();
  std::filesystem::create_directories(work);
  // The cell recorded and the HMI's settings: --config (default the simulated cell), as given.
  const CommonArgs common = cmd.common();
  const std::string config = common.config_file.empty() ? std::string(BINCELL_SOURCE_DIR) + "/config/sim.yaml" : common.config_file;
  g_extra.clear();
  for (const auto& o : common.overlays) g_extra.insert(g_extra.end(), {"--overlay", o});
  for (const auto& o : common.overrides) g_extra.insert(g_extra.end(), {"--set", o});
  double recorded_s = 0;
  if (log.empty()) {
    log = work + "/run.lcm";
    std::filesystem::remove(log);
    const auto t0 = std::chrono::steady_clock::now();
    const pid_t c = spawn(with({g_bin + "/cell-controller", "--config", config, "--lcm-url", "file://" + log + "?mode=w", "--set",
                           "sim.objects=" + std::to_string(objects), "--set", "controller.journal=" + work + "/journal.jsonl", "--set",
                           "controller.control_socket=" + work + "/control.sock", "--summary", work + "/summary.json"}),
                          work + "/cell-controller.log");
    int st = 0;
    ::waitpid(c, &st, 0);
    recorded_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) throw std::runtime_error("the recorded run failed (see " + work + "/cell-controller.log)");
  }
  if (seconds <= 0) seconds = recorded_s > 0 ? recorded_s : 60;
  nlohmann::json out = {{"log", log}, {"log_bytes", std::filesystem::file_size(log)}, {"seconds", seconds}};
  for (const int n : {1, cells}) {
    const Result r = measure(config, log, n, seconds, work);
    out[n == 1 ? "one_cell" : "cells"] = {{"cells", n},           {"cpu_percent_of_one_core", r.cpu_percent}, {"peak_rss_mb", r.rss_mb},
                                          {"duration_s", r.duration_s}, {"stream_events", r.events}, {"pictures_fetched", r.pictures},
                                          {"stream_bytes", r.bytes}};
    std::fprintf(stderr, "bench-hmi: %d cell%s: %.2f %% of one core, %.1f MB peak\n", n, n == 1 ? "" : "s", r.cpu_percent, r.rss_mb);
    if (n == cells) break;
  }
  io::writeText(json_out, out.dump(1) + "\n");
  std::printf("%s\n", out.dump(1).c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return cell::cli::runMain("bench-hmi", [&] { return toolMain(argc, argv); });
}

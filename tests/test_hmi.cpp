// cell-hmi without a browser: who may use it (loopback, the hashed token, the CSRF token, over
// seeded random headers), what it makes of the telemetry (state changes in order, counters,
// the last minute's reply times, bytes that do not decode), and its HTTP side in this process on
// 127.0.0.1 (the page, the stream, the pictures, and control requests reaching a control socket).
#include <catch2/catch.hpp>
#include <arpa/inet.h>
#include <bincell/cell_state_t.hpp>
#include <bincell/pick_result_t.hpp>
#include <bincell/rsi_health_t.hpp>
#include <bincell/view_t.hpp>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "controller/control_socket.h"
#include "hmi/hmi_access.h"
#include "hmi/hmi_feed.h"
#include "hmi/hmi_server.h"

using namespace cell;
using namespace cell::hmi;

namespace {

template <class Msg>
std::vector<uint8_t> encode(const Msg& m) {
  std::vector<uint8_t> b(static_cast<std::size_t>(m.getEncodedSize()));
  m.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

void feedState(CellFeed& f, const std::string& state, const std::string& prev, int picked, int64_t ms) {
  bincell::cell_state_t m{};
  m.utime = ms * 1000;
  m.state = state;
  m.previous = prev;
  m.why = "because";
  m.picked = picked;
  m.objects = 10;
  const auto b = encode(m);
  f.feed("BINCELL_STATE", b.data(), static_cast<int>(b.size()), ms);
}

void feedPick(CellFeed& f, bool ok, int attempts, int64_t ms) {
  bincell::pick_result_t m{};
  m.utime = ms * 1000;
  m.success = ok;
  m.kind = "cylinder";
  m.attempts = attempts;
  m.pick_s = 3;
  const auto b = encode(m);
  f.feed("BINCELL_PICK", b.data(), static_cast<int>(b.size()), ms);
}

void feedRsi(CellFeed& f, int64_t utime, int64_t per_bin) {
  bincell::rsi_health_t m{};
  m.utime = utime;
  m.link_up = true;
  m.packets = m.answered = per_bin * 16;
  for (int i = 0; i < 16; ++i) m.reply_hist[i] = per_bin;
  const auto b = encode(m);
  f.feed("BINCELL_RSI", b.data(), static_cast<int>(b.size()), utime / 1000);
}

/// One HTTP exchange with 127.0.0.1:port: the response until the server closes, or until it
/// holds `until` (a stream that stays open), or nothing arrives for `timeout_ms`.
std::string http(int port, const std::string& request, int timeout_ms = 10000, const std::string& until = "") {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  REQUIRE(::send(fd, request.data(), request.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(request.size()));
  std::string out;
  char buf[8192];
  pollfd p{fd, POLLIN, 0};
  while (::poll(&p, 1, timeout_ms) > 0) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
    if (!until.empty() && out.find(until) != std::string::npos) break;
  }
  ::close(fd);
  return out;
}

int statusOf(const std::string& response) {
  return response.size() > 12 && response.rfind("HTTP/1.1 ", 0) == 0 ? std::stoi(response.substr(9, 3)) : -1;
}

std::string bodyOf(const std::string& response) {
  const auto p = response.find("\r\n\r\n");
  return p == std::string::npos ? std::string() : response.substr(p + 4);
}

std::string post(const std::string& path, const std::string& body, const std::string& headers) {
  return "POST " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n" + headers +
         "Content-Length: " + std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body;
}

std::string get(const std::string& path) { return "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"; }

}  // namespace

TEST_CASE("HMI access: loopback, the hashed token in constant time, Basic and Bearer") {
  CHECK(sha256Hex("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string token = "a-token-for-the-panel", sha = sha256Hex(token);
  CHECK(tokenMatches(token, sha));
  CHECK(tokenMatches(token, std::string(sha.begin(), sha.end()).replace(0, 1, 1, static_cast<char>(std::toupper(sha[0])))));
  CHECK_FALSE(tokenMatches(token + "x", sha));
  CHECK_FALSE(tokenMatches(token, sha.substr(2)));
  CHECK_FALSE(tokenMatches(token, ""));
  std::string user;
  CHECK(credentialOf("Bearer abc", user) == "abc");
  CHECK(credentialOf("Basic b3BlcmF0b3I6c2VjcmV0", user) == "secret");  // operator:secret
  CHECK(user == "operator");
  CHECK(credentialOf("Basic !!!!", user).empty());
  CHECK(credentialOf("Basic b3BlcmF0b3I=", user).empty());  // "operator": no colon
  CHECK(credentialOf(nullptr, user).empty());
  CHECK(credentialOf("Digest x", user).empty());
  CHECK(authorize("127.0.0.1", nullptr, "", user) == Access::Allowed);
  CHECK(authorize("::1", nullptr, "", user) == Access::Allowed);
  CHECK(authorize("127.0.0.2", nullptr, sha, user) == Access::NeedCredential);
  CHECK(authorize("192.168.10.5", nullptr, sha, user) == Access::NeedCredential);
  CHECK(authorize("192.168.10.5", "Bearer nope", sha, user) == Access::WrongCredential);
  CHECK(authorize("192.168.10.5", ("Bearer " + token).c_str(), sha, user) == Access::Allowed);
  CHECK(authorize("192.168.10.5", ("Bearer " + token).c_str(), "", user) == Access::WrongCredential);  // no credential configured
  CHECK(sameSecret("abcd", "abcd"));
  CHECK_FALSE(sameSecret("abcd", "abce"));
  CHECK_FALSE(sameSecret("abcd", "abc"));
  CHECK_FALSE(sameSecret("", ""));
  CHECK(randomSecret().size() == 32);
  CHECK(randomSecret() != randomSecret());
}

TEST_CASE("HMI access: seeded random Authorization headers never let another address in") {
  const std::string token = "the-right-token-42", sha = sha256Hex(token);
  std::mt19937_64 rng(20261221);
  std::uniform_int_distribution<int> byte(0, 255), len(0, 80), kind(0, 3);
  static const char* b64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/=";
  int admitted = 0;
  for (int i = 0; i < 5000; ++i) {
    std::string h;
    const int k = kind(rng), n = len(rng);
    if (k == 0) h = "Bearer ";
    if (k == 1) h = "Basic ";
    for (int j = 0; j < n; ++j) h += k == 1 ? b64[byte(rng) % 65] : static_cast<char>(1 + byte(rng) % 255);
    std::string user;
    admitted += authorize("10.0.0.7", h.c_str(), sha, user) == Access::Allowed;
    // A near miss of the real token: one character changed.
    std::string near = token;
    near[static_cast<std::size_t>(byte(rng)) % near.size()] ^= static_cast<char>(1 + byte(rng) % 127);
    admitted += authorize("10.0.0.7", ("Bearer " + near).c_str(), sha, user) == Access::Allowed;
  }
  CHECK(admitted == 0);
}

TEST_CASE("HMI listen settings: loopback needs nothing, any other address needs a credential") {
  CHECK(listenProblem("127.0.0.1:8480", "").empty());
  CHECK(listenProblem("localhost:0", "").empty());
  CHECK_THAT(listenProblem("0.0.0.0:8480", ""), Catch::Contains("hmi.token_sha256"));
  CHECK_THAT(listenProblem("192.168.10.2:8480", ""), Catch::Contains("beyond loopback"));
  CHECK(listenProblem("0.0.0.0:8480", sha256Hex("abcdefghijklmnop")).empty());
  CHECK_THAT(listenProblem("0.0.0.0:8480", "1234"), Catch::Contains("64 hex"));
  CHECK_THAT(listenProblem("127.0.0.1", ""), Catch::Contains("ADDR:PORT"));
  CHECK_THAT(listenProblem("127.0.0.1:http", ""), Catch::Contains("not a number"));
  CHECK_THAT(listenProblem("127.0.0.1:70000", ""), Catch::Contains("out of range"));
}

TEST_CASE("HMI feed: state changes once each and in order, counters, the last minute of reply times") {
  CellFeed f("a", "", "BINCELL_", "");
  const uint64_t v0 = f.version();
  feedState(f, "WaitRobot", "Init", 0, 1000);
  feedState(f, "WaitRobot", "Init", 0, 1100);  // the daemon repeats its state: not a change
  feedState(f, "Scan", "WaitRobot", 0, 1200);
  feedState(f, "Pick", "Scan", 0, 1300);
  feedPick(f, true, 1, 1400);
  feedPick(f, true, 2, 1500);
  feedPick(f, false, 3, 1600);
  feedState(f, "Paused", "Pick", 2, 1700);
  CHECK(f.version() > v0);
  nlohmann::json p = f.payload(2700);
  std::vector<std::string> seen;
  for (const auto& t : p["transitions"]) seen.push_back(t["state"]);
  CHECK(seen == std::vector<std::string>{"WaitRobot", "Scan", "Pick", "Paused"});
  CHECK(p["transition_seq"] == 4);
  CHECK(f.payload(2700, 3)["transitions"].size() == 1);  // only those after the one already shown
  CHECK(p["state"] == "Paused");
  CHECK(p["time_in_state_s"].get<double>() == Approx(1.0));
  CHECK(p["picked"] == 2);
  CHECK(p["objects"] == 10);
  CHECK(p["first_attempt_success"] == 1);
  CHECK(p["failed_picks"] == 1);
  CHECK(p["picks_seen"] == 3);
  CHECK(p["last_picks"].size() == 3);
  CHECK(p["silent_s"].get<double>() == Approx(1.0));
  // Cumulative histograms a second apart for two minutes: the last minute is the difference.
  for (int s = 0; s <= 120; ++s) feedRsi(f, int64_t{s} * 1'000'000, s * 10);
  p = f.payload(200000);
  REQUIRE(p.contains("rsi"));
  for (const auto& h : p["rsi"]["hist_last_minute"]) CHECK(h.get<int64_t>() == 600);
  CHECK(p["rsi"]["link_up"] == true);
}

TEST_CASE("HMI feed: other channels and bytes that do not decode change nothing") {
  CellFeed f("a", "", "BINCELL_", "");
  feedState(f, "Scan", "Init", 0, 1000);
  const uint64_t v = f.version();
  const std::string before = f.payload(5000).dump();
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> byte(0, 255), len(0, 300);
  const char* channels[] = {"BINCELL_STATE", "BINCELL_PICK", "BINCELL_RSI", "BINCELL_VIEW", "BINCELL_CLOUD", "BINCELL_DETECTIONS",
                            "BINCELL_EVENT", "OTHER_STATE", "BINCELL_NOPE"};
  for (int i = 0; i < 3000; ++i) {
    std::vector<uint8_t> b(static_cast<std::size_t>(len(rng)));
    for (auto& x : b) x = static_cast<uint8_t>(byte(rng));
    // LCM's fingerprint heads every message: random bytes almost never carry it.
    f.feed(channels[i % 9], b.data(), static_cast<int>(b.size()), 2000);
  }
  CHECK(f.version() == v);
  CHECK(f.payload(5000).dump() == before);
  std::vector<uint8_t> img;
  CHECK_FALSE(f.picture("camera", img));
  CHECK_FALSE(f.picture("nonsense", img));
  // A view arrives: the camera picture is drawn (JPEG); the top view has nothing to show yet.
  bincell::view_t view{};
  view.width = 64;
  view.height = 48;
  view.scale = 4;
  view.fx = view.fy = 60;
  view.cx = 32;
  view.cy = 24;
  view.T_B_C[0] = view.T_B_C[5] = view.T_B_C[10] = view.T_B_C[15] = 1;
  view.encoding = "raw";
  view.n = 64 * 48;
  view.data.assign(static_cast<std::size_t>(view.n), 128);
  const auto b = encode(view);
  f.feed("BINCELL_VIEW", b.data(), static_cast<int>(b.size()), 3000);
  REQUIRE(f.picture("camera", img));
  REQUIRE(img.size() > 100);
  CHECK(img[0] == 0xFF);
  CHECK(img[1] == 0xD8);
  CHECK(f.payload(3000)["has_view"] == true);
  CHECK_FALSE(f.picture("top", img));
}

TEST_CASE("HMI server on 127.0.0.1: the page, the session, the stream, pictures and controls reaching the socket") {
  CellFeed feed("sim", "", "BINCELL_", "");
  const std::string dir = "/tmp/bincell_hmi_" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  const std::string sock = dir + "/control.sock";
  CellFeed feed2("other", "", "OTHER_", sock);
  feedState(feed, "Scan", "Init", 0, 1000);
  std::atomic<bool> pause{false}, stop{false};
  ControlServer ctl(sock, pause, stop, [] { return std::string(R"({"state":"Scan"})"); });
  ctl.start();
  HmiConfig cfg;
  cfg.listen = "127.0.0.1:0";
  HmiServer server(cfg, {&feed, &feed2});
  const int port = server.port();
  REQUIRE(port > 0);

  std::string r = http(port, get("/"));
  CHECK(statusOf(r) == 200);
  CHECK_THAT(r, Catch::Contains("text/html"));
  CHECK_THAT(r, Catch::Contains("/hmi.js"));
  CHECK_THAT(r, Catch::Contains("Content-Security-Policy: default-src 'self'"));
  CHECK(statusOf(http(port, get("/hmi.js"))) == 200);
  CHECK(statusOf(http(port, get("/hmi.css"))) == 200);
  CHECK(statusOf(http(port, get("/etc/passwd"))) == 404);
  CHECK(statusOf(http(port, get("/../CMakeLists.txt"))) == 404);
  CHECK(statusOf(http(port, "DELETE / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")) == 405);

  r = http(port, get("/api/session"));
  REQUIRE(statusOf(r) == 200);
  const nlohmann::json s = nlohmann::json::parse(bodyOf(r));
  const std::string csrf = s["csrf"];
  CHECK(csrf.size() == 32);
  CHECK(s["cells"] == nlohmann::json::array({"sim", "other"}));

  r = http(port, get("/api/status"));
  REQUIRE(statusOf(r) == 200);
  const nlohmann::json st = nlohmann::json::parse(bodyOf(r));
  CHECK(st["cells"][0]["state"] == "Scan");
  CHECK(st["cells"][1]["state"] == "unknown");

  // The stream: its first event carries every cell; the client leaves after it (however long a
  // busy machine takes to send it).
  r = http(port, get("/api/stream"), 10000, "\n\n");
  CHECK_THAT(r, Catch::Contains("text/event-stream"));
  const auto d = bodyOf(r).find("data: ");
  REQUIRE(d != std::string::npos);
  const std::string line = bodyOf(r).substr(d + 6, bodyOf(r).find("\n\n", d) - d - 6);
  CHECK(nlohmann::json::parse(line)["cells"].size() == 2);

  CHECK(statusOf(http(port, get("/api/picture?cell=0&which=camera"))) == 404);  // nothing to draw yet
  CHECK(statusOf(http(port, get("/api/picture?cell=9&which=camera"))) == 400);
  CHECK(statusOf(http(port, get("/api/picture?cell=0&which=../x"))) == 400);
  CHECK(statusOf(http(port, get("/api/nothing"))) == 404);

  // Controls: POST only, the CSRF token, JSON, a known command and cell.
  CHECK(statusOf(http(port, get("/api/control"))) == 405);
  const std::string body = R"({"cell":1,"command":"pause"})";
  CHECK(statusOf(http(port, post("/api/control", body, ""))) == 403);
  CHECK(statusOf(http(port, post("/api/control", body, "X-CSRF-Token: " + std::string(32, '0') + "\r\n"))) == 403);
  CHECK(statusOf(http(port, post("/api/control", "not json", "X-CSRF-Token: " + csrf + "\r\n"))) == 400);
  CHECK(statusOf(http(port, post("/api/control", R"({"cell":1,"command":"jump"})", "X-CSRF-Token: " + csrf + "\r\n"))) == 400);
  CHECK(statusOf(http(port, post("/api/control", R"({"cell":5,"command":"pause"})", "X-CSRF-Token: " + csrf + "\r\n"))) == 400);
  CHECK_FALSE(pause.load());
  CHECK(server.controlRequests() == 0);
  r = http(port, post("/api/control", body, "X-CSRF-Token: " + csrf + "\r\n"));
  CHECK(statusOf(r) == 200);
  CHECK(pause.load());  // it reached the daemon's socket
  CHECK(nlohmann::json::parse(bodyOf(r))["answer"]["ok"] == true);
  r = http(port, post("/api/control", R"({"cell":1,"command":"resume"})", "X-CSRF-Token: " + csrf + "\r\n"));
  CHECK(statusOf(r) == 200);
  CHECK_FALSE(pause.load());
  // A cell whose daemon is not there: the error names the socket.
  r = http(port, post("/api/control", R"({"cell":0,"command":"stop"})", "X-CSRF-Token: " + csrf + "\r\n"));
  CHECK(statusOf(r) == 502);
  CHECK_FALSE(stop.load());
  CHECK(server.controlRequests() == 3);
  ctl.stop();
  std::filesystem::remove_all(dir);
}

TEST_CASE("HMI server: pages streaming beyond hmi.max_clients are refused, and the others keep streaming") {
  CellFeed feed("sim", "", "BINCELL_", "");
  HmiConfig cfg;
  cfg.listen = "127.0.0.1:0";
  cfg.max_clients = 2;
  HmiServer server(cfg, {&feed});
  std::vector<int> open;
  for (int i = 0; i < 2; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(server.port()));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
    const std::string req = get("/api/stream");
    REQUIRE(::send(fd, req.data(), req.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(req.size()));
    // Held open: read until its first event has come.
    std::string got;
    char buf[4096];
    pollfd p{fd, POLLIN, 0};
    auto hasEvent = [&] {
      const auto d = got.find("data: ");
      return d != std::string::npos && got.find("\n\n", d) != std::string::npos;
    };
    while (!hasEvent() && ::poll(&p, 1, 10000) > 0) {
      const ssize_t n = ::read(fd, buf, sizeof buf);
      if (n <= 0) break;
      got.append(buf, static_cast<std::size_t>(n));
    }
    CHECK_THAT(got, Catch::Contains("data: "));
    open.push_back(fd);
  }
  // A third page while both stream: 503, and the page itself is still served.
  CHECK(statusOf(http(server.port(), get("/api/stream"))) == 503);
  CHECK(statusOf(http(server.port(), get("/"))) == 200);
  for (int fd : open) ::close(fd);
}

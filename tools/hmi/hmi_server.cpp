#include "hmi/hmi_server.h"

#include <civetweb.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <thread>

#include "controller/control_socket.h"
#include "hmi/hmi_access.h"
#include "hmi/hmi_assets.h"

namespace cell::hmi {
namespace {

int assetTrampoline(mg_connection* c, void* self) { return static_cast<HmiServer*>(self)->handleAsset(c); }
int apiTrampoline(mg_connection* c, void* self) { return static_cast<HmiServer*>(self)->handleApi(c); }

void sendBody(mg_connection* c, int status, const char* type, const std::string& body, const char* extra = "") {
  mg_printf(c,
            "HTTP/1.1 %d %s\r\nContent-Type: %s\r\nContent-Length: %zu\r\nCache-Control: no-store\r\n"
            "X-Content-Type-Options: nosniff\r\nX-Frame-Options: DENY\r\n%sConnection: close\r\n\r\n",
            status, mg_get_response_code_text(c, status), type, body.size(), extra);
  mg_write(c, body.data(), body.size());
}

void sendJson(mg_connection* c, int status, const nlohmann::json& j) { sendBody(c, status, "application/json", j.dump()); }

std::string queryVar(const mg_request_info* ri, const char* name) {
  if (!ri->query_string) return {};
  char buf[128];
  const int n = mg_get_var(ri->query_string, std::strlen(ri->query_string), name, buf, sizeof buf);
  return n >= 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
}

}  // namespace

HmiServer::HmiServer(const HmiConfig& cfg, std::vector<CellFeed*> cells) : cfg_(cfg), cells_(std::move(cells)), csrf_(randomSecret()) {
  const std::string problem = listenProblem(cfg_.listen, cfg_.token_sha256);
  if (!problem.empty()) throw std::runtime_error("hmi.listen: " + problem);
  mg_init_library(0);
  const std::string threads = std::to_string(cfg_.max_clients + 4);
  const char* options[] = {"listening_ports", cfg_.listen.c_str(), "num_threads", threads.c_str(), "request_timeout_ms", "10000",
                           "enable_keep_alive", "no", nullptr};
  mg_callbacks cb{};
  ctx_ = mg_start(&cb, this, options);
  if (!ctx_) {
    mg_exit_library();
    throw std::runtime_error("cannot listen on " + cfg_.listen + " (in use, or not an address of this machine)");
  }
  mg_server_port ports[4];
  if (mg_get_server_ports(ctx_, 4, ports) > 0) port_ = ports[0].port;
  mg_set_request_handler(ctx_, "/api/", apiTrampoline, this);
  mg_set_request_handler(ctx_, "/", assetTrampoline, this);
}

HmiServer::~HmiServer() {
  stopping_ = true;
  if (ctx_) mg_stop(ctx_);
  mg_exit_library();
}

bool HmiServer::admitted(mg_connection* c, std::string& user) {
  const mg_request_info* ri = mg_get_request_info(c);
  switch (authorize(ri->remote_addr, mg_get_header(c, "Authorization"), cfg_.token_sha256, user)) {
    case Access::Allowed:
      return true;
    case Access::WrongCredential:
      std::fprintf(stderr, "cell-hmi: refused %s %s from %s: wrong credential\n", ri->request_method, ri->local_uri, ri->remote_addr);
      [[fallthrough]];
    case Access::NeedCredential:
      sendBody(c, 401, "text/plain", "a credential is needed from this address\n", "WWW-Authenticate: Basic realm=\"bincell cell-hmi\"\r\n");
      return false;
  }
  return false;
}

int HmiServer::handleAsset(mg_connection* c) {
  std::string user;
  if (!admitted(c, user)) return 401;
  const mg_request_info* ri = mg_get_request_info(c);
  if (std::strcmp(ri->request_method, "GET") != 0) {
    sendBody(c, 405, "text/plain", "GET only\n", "Allow: GET\r\n");
    return 405;
  }
  std::string path = ri->local_uri ? ri->local_uri : "/";
  if (path == "/") path = "/index.html";
  for (std::size_t i = 0; i < kAssetCount; ++i)
    if (path == kAssets[i].path) {
      sendBody(c, 200, kAssets[i].type, std::string(reinterpret_cast<const char*>(kAssets[i].data), kAssets[i].size),
               "Content-Security-Policy: default-src 'self'; img-src 'self'; style-src 'self'; script-src 'self'\r\n");
      return 200;
    }
  sendBody(c, 404, "text/plain", "not found\n");
  return 404;
}

int HmiServer::handleApi(mg_connection* c) {
  std::string user;
  if (!admitted(c, user)) return 401;
  const mg_request_info* ri = mg_get_request_info(c);
  const std::string uri = ri->local_uri ? ri->local_uri : "";
  const bool get = std::strcmp(ri->request_method, "GET") == 0, post = std::strcmp(ri->request_method, "POST") == 0;
  if (uri == "/api/control") {
    if (!post) {
      sendBody(c, 405, "text/plain", "POST only\n", "Allow: POST\r\n");
      return 405;
    }
    control(c, ri->remote_addr, user);
    return 200;
  }
  if (!get) {
    sendBody(c, 405, "text/plain", "GET only\n", "Allow: GET\r\n");
    return 405;
  }
  if (uri == "/api/session") {
    nlohmann::json names = nlohmann::json::array();
    for (const auto* f : cells_) names.push_back(f->name());
    sendJson(c, 200, {{"csrf", csrf_}, {"cells", names}, {"update_hz", cfg_.update_hz}});
    return 200;
  }
  if (uri == "/api/status") {
    nlohmann::json all = nlohmann::json::array();
    const int64_t now = wallMs();
    for (const auto* f : cells_) all.push_back(f->payload(now));
    sendJson(c, 200, {{"cells", all}, {"sent_ms", now}});
    return 200;
  }
  if (uri == "/api/stream") {
    stream(c);
    return 200;
  }
  if (uri == "/api/picture") {
    const std::string cell = queryVar(ri, "cell"), which = queryVar(ri, "which");
    std::size_t i = 0;
    try {
      i = std::stoul(cell);
    } catch (const std::exception&) {
      i = cells_.size();
    }
    std::vector<uint8_t> image;
    if (i >= cells_.size() || (which != "camera" && which != "top")) {
      sendBody(c, 400, "text/plain", "expected cell=N and which=camera|top\n");
      return 400;
    }
    if (!cells_[i]->picture(which, image)) {
      sendBody(c, 404, "text/plain", "no picture yet\n");
      return 404;
    }
    sendBody(c, 200, "image/jpeg", std::string(image.begin(), image.end()));
    return 200;
  }
  sendBody(c, 404, "text/plain", "not found\n");
  return 404;
}

void HmiServer::stream(mg_connection* c) {
  if (streams_.fetch_add(1) >= cfg_.max_clients) {
    streams_.fetch_sub(1);
    sendBody(c, 503, "text/plain", "too many pages streaming (hmi.max_clients)\n");
    return;
  }
  mg_printf(c,
            "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nX-Accel-Buffering: no\r\n"
            "Connection: close\r\n\r\n");
  std::vector<uint64_t> sent_version(cells_.size(), ~0ull), sent_seq(cells_.size(), 0);
  const auto period = std::chrono::duration<double>(1.0 / cfg_.update_hz);
  auto last_write = std::chrono::steady_clock::now();
  while (!stopping_.load()) {
    bool changed = false;
    for (std::size_t i = 0; i < cells_.size(); ++i) changed |= cells_[i]->version() != sent_version[i];
    const auto now = std::chrono::steady_clock::now();
    if (changed || now - last_write > std::chrono::seconds(2)) {
      nlohmann::json all = nlohmann::json::array();
      const int64_t ms = wallMs();
      for (std::size_t i = 0; i < cells_.size(); ++i) {
        sent_version[i] = cells_[i]->version();
        nlohmann::json p = cells_[i]->payload(ms, sent_seq[i]);
        sent_seq[i] = p["transition_seq"].get<uint64_t>();
        all.push_back(std::move(p));
      }
      const std::string msg = "data: " + nlohmann::json({{"cells", all}, {"sent_ms", ms}}).dump() + "\n\n";
      if (mg_write(c, msg.data(), msg.size()) <= 0) break;  // the page went away
      last_write = now;
    }
    std::this_thread::sleep_for(period);
  }
  streams_.fetch_sub(1);
}

void HmiServer::control(mg_connection* c, const std::string& peer, const std::string& user) {
  const char* token = mg_get_header(c, "X-CSRF-Token");
  const char* type = mg_get_header(c, "Content-Type");
  if (!token || !sameSecret(token, csrf_)) {
    std::fprintf(stderr, "cell-hmi: refused a control request from %s: no or wrong CSRF token\n", peer.c_str());
    sendJson(c, 403, {{"error", "the request lacks the page's CSRF token"}});
    return;
  }
  if (!type || std::strncmp(type, "application/json", 16) != 0) {
    sendJson(c, 415, {{"error", "expected application/json"}});
    return;
  }
  std::string body;
  char buf[1024];
  for (int n; body.size() < 4096 && (n = mg_read(c, buf, sizeof buf)) > 0;) body.append(buf, static_cast<std::size_t>(n));
  nlohmann::json req;
  try {
    req = nlohmann::json::parse(body);
  } catch (const std::exception&) {
    sendJson(c, 400, {{"error", "the body is not JSON"}});
    return;
  }
  const std::string cmd = req.value("command", std::string());
  const std::size_t cell = req.contains("cell") && req["cell"].is_number_unsigned() ? req["cell"].get<std::size_t>() : cells_.size();
  if (cmd != "pause" && cmd != "resume" && cmd != "stop") {
    sendJson(c, 400, {{"error", "command must be pause, resume or stop"}});
    return;
  }
  if (cell >= cells_.size()) {
    sendJson(c, 400, {{"error", "no such cell"}});
    return;
  }
  ++controls_;
  const std::string who = user.empty() ? peer : user + "@" + peer;
  try {
    const std::string answer = controlRequest(cells_[cell]->controlSocket(), cmd);
    std::fprintf(stderr, "cell-hmi: %s sent '%s' to cell '%s': %s", who.c_str(), cmd.c_str(), cells_[cell]->name().c_str(), answer.c_str());
    nlohmann::json a;
    try {
      a = nlohmann::json::parse(answer);
    } catch (const std::exception&) {
      a = {{"raw", answer}};
    }
    sendJson(c, 200, {{"cell", cells_[cell]->name()}, {"command", cmd}, {"answer", a}});
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cell-hmi: %s sent '%s' to cell '%s': %s\n", who.c_str(), cmd.c_str(), cells_[cell]->name().c_str(), e.what());
    sendJson(c, 502, {{"error", e.what()}});
  }
}

}  // namespace cell::hmi

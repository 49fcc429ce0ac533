#include "arv_link.h"

#include <arpa/inet.h>

#include <algorithm>

namespace cell::arv {

int64_t hostNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

bool Link::take(GError*& e, std::string& out, const char* what) {
  if (!e) return false;
  out = std::string(what) + ": " + e->message;
  g_clear_error(&e);
  return true;
}

bool Link::connect(std::string& error) {
  disconnect();
  std::string name;
  in_addr ip{};
  if (!o_.address.empty()) {
    if (inet_pton(AF_INET, o_.address.c_str(), &ip) != 1) {
      error = "address '" + o_.address + "' is not a numeric IPv4 address";
      return false;
    }
    name = o_.address;  // opening by IP sends only to that address
  } else if (!o_.serial.empty() && o_.allow_discovery) {
    name = o_.serial;  // needs discovery on every interface: only when the config allows it
  } else {
    error = o_.serial.empty() ? "no address configured" : "a serial number needs allow_discovery: true (broadcast discovery)";
    return false;
  }
  GError* e = nullptr;
  camera_ = arv_camera_new(name.c_str(), &e);
  if (!camera_ || e) {
    if (!take(e, error, ("cannot open " + name).c_str())) error = "cannot open " + name;
    if (camera_) g_object_unref(camera_);
    camera_ = nullptr;
    return false;
  }
  lost_.store(false);
  backoff_ms_ = 0;
  lost_handler_ = g_signal_connect(arv_camera_get_device(camera_), "control-lost", G_CALLBACK(onControlLost), this);
  if (arv_camera_is_gv_device(camera_)) {
    if (o_.packet_size > 0) arv_camera_gv_set_packet_size(camera_, o_.packet_size, &e);
    else arv_camera_gv_auto_packet_size(camera_, &e);
    if (take(e, error, "packet size")) return false;
  }
  return true;
}

bool Link::startStream(std::string& error) {
  if (!camera_) {
    error = "not connected";
    return false;
  }
  stopStream();
  GError* e = nullptr;
  arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
  if (take(e, error, "acquisition mode")) return false;
  const guint payload = arv_camera_get_payload(camera_, &e);
  if (take(e, error, "payload")) return false;
  stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &e);
  if (!stream_ || e) {
    if (!take(e, error, "stream")) error = "cannot create the stream";
    stream_ = nullptr;
    return false;
  }
  // The pool is allocated once here; acquisition only recycles it.
  for (int i = 0; i < o_.buffers; ++i) arv_stream_push_buffer(stream_, arv_buffer_new_allocate(payload));
  have_id_ = false;
  arv_camera_start_acquisition(camera_, &e);
  if (take(e, error, "start acquisition")) {
    stopStream();
    return false;
  }
  return true;
}

void Link::stopStream() {
  if (!stream_) return;
  if (camera_) {
    GError* e = nullptr;
    arv_camera_stop_acquisition(camera_, &e);
    g_clear_error(&e);
  }
  g_object_unref(stream_);
  stream_ = nullptr;
}

void Link::disconnect() {
  stopStream();
  if (camera_) {
    if (lost_handler_) g_signal_handler_disconnect(arv_camera_get_device(camera_), lost_handler_);
    lost_handler_ = 0;
    g_object_unref(camera_);
    camera_ = nullptr;
  }
}

void Link::markLost() {
  lost_.store(true);
  backoff_ms_ = backoff_ms_ == 0 ? o_.reconnect_min_ms : std::min(backoff_ms_ * 2, o_.reconnect_max_ms);
  next_try_ = std::chrono::steady_clock::now() + std::chrono::milliseconds(backoff_ms_);
}

bool Link::reconnectDue() { return std::chrono::steady_clock::now() >= next_try_; }

uint64_t Link::frameGap(uint64_t id64) {
  const auto id = static_cast<uint16_t>(id64 & 0xFFFF);
  if (id == 0) return 0;
  uint64_t gap = 0;
  if (have_id_) {
    // Ids run 1..65535 and wrap to 1.
    const int d = (static_cast<int>(id) - static_cast<int>(last_id_) + 65535) % 65535;
    gap = d > 0 ? static_cast<uint64_t>(d - 1) : 0;
  }
  have_id_ = true;
  last_id_ = id;
  return gap;
}

}  // namespace cell::arv

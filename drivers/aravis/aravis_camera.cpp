#include "drivers/aravis/aravis_camera.h"

#include <cstring>

#include "arv_link.h"
#include "drivers/aravis/pixel_convert.h"
#include "drivers/aravis/scancontrol_profile.h"

namespace cell {

struct AravisCamera::Impl {
  explicit Impl(const CameraConfig& c)
      : cfg(c), link({c.address, c.serial, c.allow_discovery, c.buffers, c.packet_size, c.reconnect_min_ms, c.reconnect_max_ms}) {}
  CameraConfig cfg;
  arv::Link link;
  scancontrol::ClockMapper clock;
  CameraCounters counters;
  std::string error;
  bool open = false;
  bool started = false;
  int width = 0, height = 0;
  std::string format;

  DriverStatus fail(DriverStatus s, std::string msg) {
    error = std::move(msg);
    return s;
  }
  DriverStatus applySettings() {
    ArvCamera* cam = link.camera();
    GError* e = nullptr;
    arv_camera_set_pixel_format_from_string(cam, cfg.pixel_format.c_str(), &e);
    if (arv::Link::take(e, error, ("pixel format " + cfg.pixel_format).c_str())) return DriverStatus::InvalidArgument;
    arv_camera_set_exposure_time(cam, cfg.exposure_us, &e);
    if (arv::Link::take(e, error, "exposure")) return DriverStatus::InvalidArgument;
    arv_camera_set_gain(cam, cfg.gain_db, &e);
    if (arv::Link::take(e, error, "gain")) return DriverStatus::InvalidArgument;
    if (cfg.frame_rate_hz > 0) {
      arv_camera_set_frame_rate(cam, cfg.frame_rate_hz, &e);
      if (arv::Link::take(e, error, "frame rate")) return DriverStatus::InvalidArgument;
    }
    const DriverStatus t = trigger(cfg.trigger == "software" ? TriggerMode::Software
                                   : cfg.trigger == "hardware" ? TriggerMode::Hardware : TriggerMode::FreeRun);
    if (t != DriverStatus::Ok) return t;
    gint x = 0, y = 0;
    arv_camera_get_region(cam, &x, &y, &width, &height, &e);
    if (arv::Link::take(e, error, "region")) return DriverStatus::DeviceError;
    const char* pf = arv_camera_get_pixel_format_as_string(cam, &e);
    format = pf ? pf : "";
    g_clear_error(&e);
    return DriverStatus::Ok;
  }
  DriverStatus trigger(TriggerMode m) {
    ArvCamera* cam = link.camera();
    GError* e = nullptr;
    if (m == TriggerMode::FreeRun) arv_camera_clear_triggers(cam, &e);
    else arv_camera_set_trigger(cam, m == TriggerMode::Software ? "Software" : cfg.hardware_trigger_source.c_str(), &e);
    if (arv::Link::take(e, error, "trigger")) return DriverStatus::InvalidArgument;
    cfg.trigger = m == TriggerMode::Software ? "software" : m == TriggerMode::Hardware ? "hardware" : "free_run";
    return DriverStatus::Ok;
  }
  DriverStatus connect() {
    if (!link.connect(error)) {
      link.markLost();
      return DriverStatus::Disconnected;
    }
    return applySettings();
  }
  // After a loss: reconnect and restart the stream when the back-off allows.
  DriverStatus recover() {
    if (!link.reconnectDue()) return DriverStatus::Disconnected;
    link.disconnect();
    DriverStatus s = connect();
    if (s != DriverStatus::Ok) return s;
    if (!link.startStream(error)) {
      link.markLost();
      return DriverStatus::Disconnected;
    }
    clock.reset();
    ++counters.reconnects;
    started = true;
    return DriverStatus::Ok;
  }
};

AravisCamera::AravisCamera(const CameraConfig& cfg) : d_(std::make_unique<Impl>(cfg)) {}
AravisCamera::~AravisCamera() { close(); }

DriverStatus AravisCamera::open() {
  const DriverStatus s = d_->connect();
  d_->open = s == DriverStatus::Ok;
  return s;
}

DriverStatus AravisCamera::start() {
  if (!d_->open) return DriverStatus::NotOpen;
  if (d_->link.lost() || !d_->link.connected()) return d_->recover();
  if (d_->started) return DriverStatus::Ok;
  if (!d_->link.startStream(d_->error)) return DriverStatus::DeviceError;
  d_->clock.reset();
  d_->started = true;
  return DriverStatus::Ok;
}

DriverStatus AravisCamera::grab(Image& out, int timeout_ms) {
  Impl& d = *d_;
  if (!d.open) return DriverStatus::NotOpen;
  if (d.link.lost()) {
    if (d.started) {
      d.started = false;
      d.link.markLost();
      d.error = "control of the camera lost";
      return DriverStatus::Disconnected;
    }
    if (d.recover() != DriverStatus::Ok) return DriverStatus::Disconnected;
  }
  if (!d.started) return DriverStatus::NotStarted;
  if (d.cfg.trigger == "software") {
    GError* e = nullptr;
    arv_camera_software_trigger(d.link.camera(), &e);
    if (arv::Link::take(e, d.error, "software trigger")) return DriverStatus::DeviceError;
  }
  ArvBuffer* b = d.link.pop(timeout_ms);
  const int64_t host = arv::hostNowNs();
  if (!b) {
    ++d.counters.timeouts;
    if (!d.link.lost()) return DriverStatus::Timeout;
    d.started = false;
    d.link.markLost();
    d.error = "control of the camera lost (it stopped answering the heartbeat)";
    return DriverStatus::Disconnected;
  }
  const uint64_t gap = d.link.frameGap(arv_buffer_get_frame_id(b));
  d.counters.dropped += gap;
  if (arv_buffer_get_status(b) != ARV_BUFFER_STATUS_SUCCESS) {
    ++d.counters.dropped;  // incomplete: packets missing
    d.link.push(b);
    return DriverStatus::Corrupt;
  }
  const int w = arv_buffer_get_image_width(b), h = arv_buffer_get_image_height(b);
  size_t size = 0;
  const auto* data = static_cast<const uint8_t*>(arv_buffer_get_image_data(b, &size));
  const ArvPixelFormat pf = arv_buffer_get_image_pixel_format(b);
  if (!frameToGrey(static_cast<uint32_t>(pf), data, size, w, h, out, d.error)) {
    // A format we do not convert, or a buffer short of its size: an error with the format's
    // name, never a frame of the wrong pixels.
    ++d.counters.corrupt;
    d.link.push(b);
    return DriverStatus::Corrupt;
  }
  out.frame_id = static_cast<uint16_t>(arv_buffer_get_frame_id(b) & 0xFFFF);
  const auto dev_ts = static_cast<int64_t>(arv_buffer_get_timestamp(b));
  out.stamp_ns = (dev_ts > 0 ? d.clock.map(dev_ts, host) : host) + static_cast<int64_t>(d.cfg.exposure_us * 500.0);
  d.link.push(b);
  ++d.counters.frames;
  return DriverStatus::Ok;
}

DriverStatus AravisCamera::stop() {
  if (!d_->open) return DriverStatus::NotOpen;
  d_->link.stopStream();
  d_->started = false;
  return DriverStatus::Ok;
}

void AravisCamera::close() {
  if (!d_) return;
  d_->link.disconnect();
  d_->open = d_->started = false;
}

DriverStatus AravisCamera::setExposureUs(double us) {
  if (!d_->open || !d_->link.connected()) return DriverStatus::NotOpen;
  GError* e = nullptr;
  arv_camera_set_exposure_time(d_->link.camera(), us, &e);
  if (arv::Link::take(e, d_->error, "exposure")) return DriverStatus::InvalidArgument;
  d_->cfg.exposure_us = us;
  return DriverStatus::Ok;
}

DriverStatus AravisCamera::setGainDb(double db) {
  if (!d_->open || !d_->link.connected()) return DriverStatus::NotOpen;
  GError* e = nullptr;
  arv_camera_set_gain(d_->link.camera(), db, &e);
  if (arv::Link::take(e, d_->error, "gain")) return DriverStatus::InvalidArgument;
  d_->cfg.gain_db = db;
  return DriverStatus::Ok;
}

DriverStatus AravisCamera::setTrigger(TriggerMode mode) {
  if (!d_->open || !d_->link.connected()) return DriverStatus::NotOpen;
  return d_->trigger(mode);
}

CameraCounters AravisCamera::counters() const { return d_->counters; }
std::string AravisCamera::lastError() const { return d_->error; }
std::string AravisCamera::pixelFormat() const { return d_->format; }
int AravisCamera::width() const { return d_->width; }
int AravisCamera::height() const { return d_->height; }

}  // namespace cell

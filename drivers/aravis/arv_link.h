#pragma once
// Private to the Aravis drivers: one GigE Vision device with its stream and buffer pool, the
// control-lost signal and the reconnect back-off. Not a public header (it includes arv.h).
#include <arv.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>

namespace cell::arv {

struct LinkOptions {
  std::string address;        ///< numeric IPv4
  std::string serial;         ///< only with allow_discovery
  bool allow_discovery = false;
  int buffers = 8;
  int packet_size = 0;        ///< 0: negotiate
  int reconnect_min_ms = 200;
  int reconnect_max_ms = 5000;
};

class Link {
 public:
  explicit Link(LinkOptions o) : o_(std::move(o)) {}
  ~Link() { disconnect(); }
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  /// Open the device (no discovery unless allowed). False with `error` set.
  bool connect(std::string& error);
  /// Stream with the buffer pool, then start acquisition.
  bool startStream(std::string& error);
  void stopStream();
  void disconnect();
  bool connected() const { return camera_ != nullptr; }
  bool streaming() const { return stream_ != nullptr; }
  /// The device said control is lost (heartbeat failed), or it was never reached.
  bool lost() const { return lost_.load(); }
  /// After a loss: may we try to reconnect now? (doubling back-off)
  bool reconnectDue();
  void markLost();

  ArvBuffer* pop(int timeout_ms) { return stream_ ? arv_stream_timeout_pop_buffer(stream_, static_cast<guint64>(timeout_ms) * 1000) : nullptr; }
  void push(ArvBuffer* b) {
    if (stream_) arv_stream_push_buffer(stream_, b);
    else g_object_unref(b);
  }
  ArvCamera* camera() { return camera_; }
  ArvDevice* device() { return camera_ ? arv_camera_get_device(camera_) : nullptr; }

  /// Frame-id bookkeeping: returns the frames missing before `id` (16-bit, 0 never used).
  uint64_t frameGap(uint64_t id);

  /// Turn a GError into a message and free it; true if there was one.
  static bool take(GError*& e, std::string& out, const char* what);

 private:
  static void onControlLost(ArvDevice*, gpointer self) { static_cast<Link*>(self)->lost_.store(true); }

  LinkOptions o_;
  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  gulong lost_handler_ = 0;
  std::atomic<bool> lost_{false};
  int backoff_ms_ = 0;
  std::chrono::steady_clock::time_point next_try_{};
  bool have_id_ = false;
  uint16_t last_id_ = 0;
};

/// Host monotonic time in ns (the cell's steady clock).
int64_t hostNowNs();

}  // namespace cell::arv

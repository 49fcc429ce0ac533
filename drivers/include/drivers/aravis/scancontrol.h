#pragma once
// Micro-Epsilon scanCONTROL laser line scanner over GigE Vision, through Aravis.
//
// open() connects by numeric IP and programs shutter and idle time (rate = 1 / (shutter +
// idle)) and the trigger through the vendor registers; start() streams profile frames into a
// pre-allocated buffer pool; each frame is decoded (scancontrol_profile.h) into profiles in
// metres, stamped from the profile's own timestamp block mapped onto the monotonic clock, and
// checked against the 24-bit profile counter for lost and duplicate profiles. Container
// frames yield several profiles, delivered in order by successive grab() calls.
#include <memory>
#include <string>

#include "drivers/config.h"
#include "drivers/line_scanner.h"

namespace cell {

class ScanControlScanner : public LineScanner {
 public:
  /// `program_registers` false skips the vendor register writes (a plain GigE Vision device
  /// serving profile-shaped frames, as in the tests).
  explicit ScanControlScanner(const ScannerConfig& cfg, bool program_registers = true);
  ~ScanControlScanner() override;
  ScanControlScanner(const ScanControlScanner&) = delete;
  ScanControlScanner& operator=(const ScanControlScanner&) = delete;

  DriverStatus open() override;
  DriverStatus start() override;
  DriverStatus grab(Profile& out, int timeout_ms) override;
  DriverStatus stop() override;
  void close() override;
  ScannerCounters counters() const override;
  std::string lastError() const override;

  /// Vendor register addresses.
  static constexpr uint32_t kRegIdleTime = 0xf0f00800;
  static constexpr uint32_t kRegShutterTime = 0xf0f0081c;
  static constexpr uint32_t kRegTrigger = 0xf0f00830;

  struct Impl;

 private:
  std::unique_ptr<Impl> d_;
};

}  // namespace cell

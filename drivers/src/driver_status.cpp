#include "drivers/camera.h"

namespace cell {

const char* toString(DriverStatus s) {
  switch (s) {
    case DriverStatus::Ok: return "ok";
    case DriverStatus::Timeout: return "timeout";
    case DriverStatus::NotOpen: return "not_open";
    case DriverStatus::NotStarted: return "not_started";
    case DriverStatus::Disconnected: return "disconnected";
    case DriverStatus::Corrupt: return "corrupt";
    case DriverStatus::InvalidArgument: return "invalid_argument";
    case DriverStatus::DeviceError: return "device_error";
  }
  return "?";
}

}  // namespace cell

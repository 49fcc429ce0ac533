#pragma once
// Process CPU time (user + system) for the benchmark figures "CPU per frame".
#include <sys/resource.h>

namespace cell::io {

inline double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

}  // namespace cell::io

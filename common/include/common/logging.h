#pragma once
// The one logger setup of every bincell executable (spdlog): console, optional file, level.
#include <string>

namespace cell {

struct LoggingConfig {
  std::string level = "info";  ///< trace, debug, info, warn, error, off
  std::string file;            ///< empty: console only

  template <class V>
  void visit(V& v) {
    v.choice("level", level, {"trace", "debug", "info", "warn", "error", "off"});
    v("file", file);
  }
};

/// Install the default logger. Throws std::runtime_error when the file cannot be opened.
void setupLogging(const LoggingConfig& cfg, const std::string& program);

}  // namespace cell

#pragma once
// The one configuration loader of every bincell executable.
#include <stdexcept>
#include <string>
#include <vector>

#include "controller/cell_config.h"

namespace cell {

/// Load `file` (empty: the embedded config/sim.yaml), apply `overrides` ("key.path=value",
/// value in YAML syntax), and decode strictly. Throws ConfigError.
CellConfig loadConfig(const std::string& file, const std::vector<std::string>& overrides);

/// The text of config/sim.yaml embedded at build time.
const char* embeddedSimYaml();

/// Command-line options common to every executable: --config FILE, --set k=v (repeatable),
/// --log-level L. Unrecognised arguments are left in `rest` for the program.
struct CommonArgs {
  std::string config_file;
  std::vector<std::string> overrides;
  std::string log_level;
  std::vector<std::string> rest;
};
CommonArgs parseCommonArgs(int argc, char** argv);

/// Parse args, load the config and set up logging. On a ConfigError it prints the message
/// to stderr and exits with status 2, having changed nothing.
CellConfig loadConfigOrExit(const CommonArgs& args, const std::string& program);

}  // namespace cell

#pragma once
// The one configuration loader of every bincell executable.
#include <stdexcept>
#include <string>
#include <vector>

#include "common/cli.h"
#include "controller/cell_config.h"

namespace cell {

/// Load `file` (empty: the embedded config/sim.yaml), apply `overrides` ("key.path=value",
/// value in YAML syntax), and decode strictly. Throws ConfigError.
/// `overlays` are YAML files merged over it first, in order (a calibration's or a fit's
/// fragment); errors in their keys name the overlay's file and line.
CellConfig loadConfig(const std::string& file, const std::vector<std::string>& overrides,
                      const std::vector<std::string>& overlays = {});

/// Every key of `cfg` as YAML (the effective configuration: cell-controller --print-config).
std::string dumpConfig(const CellConfig& cfg);

/// The text of config/sim.yaml embedded at build time.
const char* embeddedSimYaml();

/// Load the config named by the common options and set up logging. On a ConfigError it prints the message
/// to stderr and exits with status 2, having changed nothing.
CellConfig loadConfigOrExit(const CommonArgs& args, const std::string& program);

}  // namespace cell

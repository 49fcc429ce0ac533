#pragma once
// cell-calibrate's bin procedure: one full scan of the bin as the controller sweeps it, the bin
// located from its floor, walls and rims (perception::locateBin), and the config fragment.
#include <atomic>
#include <nlohmann/json.hpp>
#include <string>

#include "controller/cell_config.h"
#include "controller/cell_wait.h"
#include "controller/devices.h"
#include "perception/bin_locate.h"

namespace cell::calib {

struct BinRun {
  bool ok = false;
  std::string error;
  perception::BinLocation location;
  int64_t duration_ns = 0;
  nlohmann::json report() const;
};

BinRun locateBinOnCell(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop = nullptr);

/// The fragment: bin.T_B_bin and bin.inner_size_m as found.
std::string binFragment(const BinRun& run, const std::string& provenance);

}  // namespace cell::calib

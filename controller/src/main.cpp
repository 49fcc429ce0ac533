// cell-controller: the bincell daemon.
#include <cstdio>
#include <string>

#include "controller/config_loader.h"

namespace {
void usage() {
  std::puts(
      "usage: cell-controller [--config FILE] [--set key.path=value]... [--log-level L]\n"
      "                       [--check-config] [--summary OUT.json]");
}
}  // namespace

int main(int argc, char** argv) {
  cell::CommonArgs args;
  try {
    args = cell::parseCommonArgs(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cell-controller: %s\n", e.what());
    return 2;
  }
  bool check_only = false;
  for (const auto& a : args.rest) {
    if (a == "--check-config") check_only = true;
    else if (a == "--help" || a == "-h") { usage(); return 0; }
  }
  const cell::CellConfig cfg = cell::loadConfigOrExit(args, "cell-controller");
  (void)cfg;
  if (check_only) {
    std::printf("%s: configuration is valid\n",
                args.config_file.empty() ? "<embedded config/sim.yaml>" : args.config_file.c_str());
    return 0;
  }
  std::fprintf(stderr,
               "cell-controller: the state machine is not built yet; only --check-config works\n");
  return 1;
}

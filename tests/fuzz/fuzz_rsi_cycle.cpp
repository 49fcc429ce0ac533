// libFuzzer target for the pure RSI cycle: the fuzzer's bytes choose the limits and a sequence of
// packets (valid frames with extreme values, raw bytes, duplicates, IPOC jumps, parse errors),
// trajectories, holds, stops and new sessions; tests/rsi_cycle_harness.h checks the invariants
// on every cycle and a violation aborts with its description (a crash libFuzzer reports and
// keeps as a reproducer). Hangs are caught by libFuzzer's -timeout.
#include <cstdio>
#include <cstdlib>

#include "rsi_cycle_harness.h"

#ifndef RSI_FUZZ_MAX_CYCLES
#define RSI_FUZZ_MAX_CYCLES 16
#endif
constexpr uint64_t kMaxCycles = RSI_FUZZ_MAX_CYCLES;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cell::test::ByteSource in(data, size);
  cell::RsiConfig cfg;
  try {
    cfg = cell::test::CycleHarness::config(in);
  } catch (const std::exception&) {
    return 0;  // an invalid config is refused at start; nothing to drive
  }
  cell::test::CycleHarness h(cfg);
  // Short sequences (a few dozen cycles, kMaxLen bytes): many executions with the sanitizers
  // on. Long ones (whole motions and their ramps) are the seeded property test's (CTest) and
  // tools/fuzz.sh cycle-long's.
  if (!h.run(in, kMaxCycles)) {
    std::fprintf(stderr, "RSI cycle invariant violated: %s\n", h.violation());
    std::abort();
  }
  return 0;
}

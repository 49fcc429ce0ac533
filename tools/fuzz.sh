#!/usr/bin/env bash
# Fuzz the RSI link with libFuzzer (clang, address + undefined sanitizers).
#   tools/fuzz.sh [parser|cycle] [RUNS] [extra libFuzzer flags...]
#     parser  the <Rob> parser and the <Sen> writer (default; corpus tests/fuzz/corpus)
#     cycle   the pure cycle function driven with packet, trajectory and request sequences,
#             asserting the invariants of tests/rsi_cycle_harness.h on every cycle
#   RUNS defaults to 10,000,000 executions. FUZZ_SANITIZE (default address,undefined) picks the
#   sanitizers, e.g. FUZZ_SANITIZE=undefined for a long campaign at several times the speed.
# Installs clang-14 and its fuzzer runtime when missing (Debian packages).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
target=${1:-parser}
case "$target" in parser|cycle) shift || true ;; *) target=parser ;; esac
runs=${1:-10000000}
[ $# -gt 0 ] && shift
for p in clang-14 libclang-rt-14-dev; do
  if ! dpkg -s "$p" >/dev/null 2>&1; then
    sudo_cmd=(); [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
    "${sudo_cmd[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends clang-14 libclang-rt-14-dev
    break
  fi
done
out=$root/build-fuzz
san=${FUZZ_SANITIZE:-address,undefined}
flags=(-std=c++20 -O2 -g -fsanitize=fuzzer,$san -fno-sanitize-recover=undefined -I"$root/kuka_rsi/include")
rsi_src=("$root/kuka_rsi/src/rsi_parser.cpp" "$root/kuka_rsi/src/rsi_writer.cpp" "$root/kuka_rsi/src/sen_parser.cpp")
mkdir -p "$out/corpus-$target"
if [ "$target" = parser ]; then
  cp -n "$root"/tests/fuzz/corpus/* "$out/corpus-$target/" 2>/dev/null || true
  clang++-14 "${flags[@]}" "$root/tests/fuzz/fuzz_rsi_parser.cpp" "${rsi_src[@]}" -o "$out/fuzz_rsi_parser"
  bin=$out/fuzz_rsi_parser
  max_len=4096
else
  # The arithmetic underneath (geometry, kinematics, trajectories) is compiled with the
  # sanitizers but without coverage: the fuzzer steers by the cycle's decisions, not by the
  # branches of atan2's callers, and runs several times faster.
  inc=(-I"$root/kuka_rsi/include" -I"$root/common/include" -I"$root/tests" -I/usr/include/eigen3)
  objs=()
  for src in kuka_rsi/src/trajectory.cpp kuka_rsi/src/kinematics.cpp common/src/geometry.cpp; do
    o=$out/$(basename "$src" .cpp)-${san//,/-}.o
    clang++-14 -std=c++20 -O2 -g -fsanitize=$san -fno-sanitize-recover=undefined "${inc[@]}" -c "$root/$src" -o "$o"
    objs+=("$o")
  done
  # Edge coverage without comparison tracing: the cycle compares doubles, which tracing makes
  # several times slower without guiding the fuzzer anywhere useful.
  clang++-14 -std=c++20 -O2 -g -fsanitize=fuzzer-no-link,$san -fno-sanitize-coverage=trace-cmp -fno-sanitize-recover=undefined \
    "${inc[@]}" "$root/tests/fuzz/fuzz_rsi_cycle.cpp" "${rsi_src[@]}" "$root/kuka_rsi/src/rsi_cycle.cpp" \
    "${objs[@]}" -fsanitize=fuzzer,$san -o "$out/fuzz_rsi_cycle-${san//,/-}"
  bin=$out/fuzz_rsi_cycle-${san//,/-}
  max_len=96
fi
echo "fuzz.sh: $bin -runs=$runs $* $out/corpus-$target"
cd "$out"  # crash and timeout reproducers land here
"$bin" -runs="$runs" -max_len=$max_len -timeout=5 -print_final_stats=1 "$@" "$out/corpus-$target" 2>&1 | tail -25

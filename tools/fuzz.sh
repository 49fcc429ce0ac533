#!/usr/bin/env bash
# Fuzz the RSI parser with libFuzzer (clang, address + undefined sanitizers).
#   tools/fuzz.sh [RUNS]      default 10,000,000 executions; the corpus is tests/fuzz/corpus
# Installs clang-14 and its fuzzer runtime when missing (Debian packages).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
runs=${1:-10000000}
for p in clang-14 libclang-rt-14-dev; do
  if ! dpkg -s "$p" >/dev/null 2>&1; then
    sudo_cmd=(); [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
    "${sudo_cmd[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends clang-14 libclang-rt-14-dev
    break
  fi
done
out=$root/build-fuzz
mkdir -p "$out/corpus"
cp -n "$root"/tests/fuzz/corpus/* "$out/corpus/" 2>/dev/null || true
clang++-14 -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
  -I"$root/kuka_rsi/include" "$root/tests/fuzz/fuzz_rsi_parser.cpp" \
  "$root/kuka_rsi/src/rsi_parser.cpp" "$root/kuka_rsi/src/rsi_writer.cpp" -o "$out/fuzz_rsi_parser"
echo "fuzz.sh: $out/fuzz_rsi_parser -runs=$runs $out/corpus"
"$out/fuzz_rsi_parser" -runs="$runs" -max_len=4096 -print_final_stats=1 "$out/corpus" 2>&1 | tail -25

#!/usr/bin/env bash
# Checks tools/cell-controller.service offline: systemd-analyze verify and security.
set -euo pipefail
src=$1
bin=$2
command -v systemd-analyze >/dev/null || { echo "systemd-analyze not installed: skipped"; exit 77; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
sed "s|/usr/local/bin/cell-controller|$bin/cell-controller|g" "$src/tools/cell-controller.service" > "$dir/cell-controller.service"
out=$(systemd-analyze verify "$dir/cell-controller.service" 2>&1 || true)
if [ -n "$out" ]; then echo "verify: $out"; exit 1; fi
sec=$(systemd-analyze security --offline=yes "$dir/cell-controller.service" 2>&1 | grep 'Overall exposure level')
echo "$sec"
score=$(echo "$sec" | sed -E 's/.*: ([0-9.]+).*/\1/')
awk -v s="$score" 'BEGIN { exit !(s <= 2.0) }' || { echo "exposure $score is above 2.0"; exit 1; }
# No cell-network address in the unit itself: they come from the config (--print-unit-dropin).
if grep -E '^IPAddressAllow=.*[0-9]+\.[0-9]+' "$src/tools/cell-controller.service"; then echo "an address is hard-coded in the unit"; exit 1; fi
grep -q '^IPAddressAllow=localhost multicast$' "$src/tools/cell-controller.service"
# The drop-in from a real-cell config names its robot, camera and scanner, and verifies.
mkdir -p "$dir/cell-controller.service.d"
"$bin/cell-controller" --config "$src/config/cell.yaml" --print-unit-dropin > "$dir/cell-controller.service.d/addresses.conf"
grep -q '^IPAddressAllow=192.168.10.11 192.168.10.20 192.168.10.21$' "$dir/cell-controller.service.d/addresses.conf" ||
  { echo "drop-in:"; cat "$dir/cell-controller.service.d/addresses.conf"; exit 1; }
out=$(systemd-analyze verify "$dir/cell-controller.service" 2>&1 || true)
if [ -n "$out" ]; then echo "verify with the drop-in: $out"; exit 1; fi
grep -q '^Type=notify' "$src/tools/cell-controller.service"
grep -q '^CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK$' "$src/tools/cell-controller.service"
# The operator page's unit beside it: as hardened, no capabilities, loopback and multicast only.
sed "s|/usr/local/bin/cell-hmi|$bin/cell-hmi|g" "$src/tools/cell-hmi.service" > "$dir/cell-hmi.service"
out=$(systemd-analyze verify "$dir/cell-hmi.service" 2>&1 || true)
if [ -n "$out" ]; then echo "verify cell-hmi: $out"; exit 1; fi
sec=$(systemd-analyze security --offline=yes "$dir/cell-hmi.service" 2>&1 | grep 'Overall exposure level')
echo "$sec"
score=$(echo "$sec" | sed -E 's/.*: ([0-9.]+).*/\1/')
awk -v s="$score" 'BEGIN { exit !(s <= 2.0) }' || { echo "cell-hmi exposure $score is above 2.0"; exit 1; }
grep -q '^CapabilityBoundingSet=$' "$src/tools/cell-hmi.service"
grep -q '^IPAddressAllow=localhost multicast$' "$src/tools/cell-hmi.service"
echo "unit ok"

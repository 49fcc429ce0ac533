#!/usr/bin/env bash
# Checks tools/cell-controller.service and tools/cell-hmi.service offline: systemd-analyze verify
# and security.
set -euo pipefail
src=$1
bin=$2
command -v systemd-analyze >/dev/null || { echo "systemd-analyze not installed: skipped"; exit 77; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# A unit with its program from this build: it verifies, and its exposure is at most 2.0.
check_unit() {
  local name=$1
  sed "s|/usr/local/bin/$name|$bin/$name|g" "$src/tools/$name.service" > "$dir/$name.service"
  local out sec score
  out=$(systemd-analyze verify "$dir/$name.service" 2>&1 || true)
  if [ -n "$out" ]; then echo "verify $name: $out"; exit 1; fi
  sec=$(systemd-analyze security --offline=yes "$dir/$name.service" 2>&1 | grep 'Overall exposure level')
  echo "$sec"
  score=$(echo "$sec" | sed -E 's/.*: ([0-9.]+).*/\1/')
  awk -v s="$score" 'BEGIN { exit !(s <= 2.0) }' || { echo "$name exposure $score is above 2.0"; exit 1; }
}
check_unit cell-controller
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
check_unit cell-hmi
grep -q '^CapabilityBoundingSet=$' "$src/tools/cell-hmi.service"
grep -q '^IPAddressAllow=localhost multicast$' "$src/tools/cell-hmi.service"
echo "unit ok"

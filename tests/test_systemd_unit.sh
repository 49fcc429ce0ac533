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
awk -v s="$score" 'BEGIN { exit !(s <= 3.0) }' || { echo "exposure $score is above 3.0"; exit 1; }
grep -q '^Type=notify' "$src/tools/cell-controller.service"
grep -q '^CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK$' "$src/tools/cell-controller.service"
echo "unit ok"

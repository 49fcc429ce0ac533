#!/usr/bin/env bash
# The main job: build (only what changed), then run the simulated cell until its bin is empty.
#   tools/run-sim.sh [--monitor] [--set key.path=value]...
#   --monitor   watch it live in cell-monitor: the cell and the monitor run in a private network
#               namespace (only loopback, multicast routed to it), so the telemetry's multicast
#               never leaves this machine; q in the monitor ends both.
# Each run is a fresh simulated bin: a new segment of out/sim/journal.jsonl.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
monitor=0
args=()
for a in "$@"; do
  case "$a" in
    --monitor) monitor=1 ;;
    *) args+=("$a") ;;
  esac
done
"$here/setup.sh"
cd "$root"
mkdir -p out/sim
cmd=(build/bin/cell-controller --config config/sim.yaml --summary out/sim/summary.json)
if [ "$monitor" -eq 0 ]; then
  echo "run-sim.sh: ${cmd[*]} ${args[*]:-}"
  exec "${cmd[@]}" "${args[@]}"
fi

url='udpm://239.255.76.67:7667?ttl=0'
ns=(unshare -n)
[ "$(id -u)" -eq 0 ] || ns=(unshare -rn)  # an unprivileged user namespace where root is not at hand
if ! "${ns[@]}" true 2>/dev/null; then
  echo "run-sim.sh: --monitor needs a private network namespace (${ns[*]}), which this machine refuses" >&2
  exit 1
fi
echo "run-sim.sh: ${cmd[*]} --lcm-url '$url' ${args[*]:-}  (log: out/sim/controller.log), watched by cell-monitor"
# Inside the namespace: loopback up, multicast to it; the cell in the background (its log to a
# file, the monitor owns the terminal); when the monitor ends, the cell started here is stopped.
exec "${ns[@]}" bash -c '
  set -u
  ip link set lo up && ip route add 224.0.0.0/4 dev lo || { echo "run-sim.sh: cannot set up the namespace network" >&2; exit 1; }
  url=$1; shift
  "$@" --lcm-url "$url" >out/sim/controller.log 2>&1 &
  cell=$!
  build/bin/cell-monitor --config config/sim.yaml --lcm-url "$url"
  if kill -0 "$cell" 2>/dev/null; then kill -TERM "$cell"; fi
  wait "$cell"
  status=$?
  tail -n 1 out/sim/controller.log
  exit $status
' run-sim "$url" "${cmd[@]}" "${args[@]}"

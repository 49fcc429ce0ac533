#!/usr/bin/env bash
# The main job: build, then run the simulated cell until its bin is empty.
#   tools/run-sim.sh [--set key.path=value]...
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
"$here/setup.sh"
cd "$root"
mkdir -p out/sim
echo "run-sim.sh: build/bin/cell-controller --config config/sim.yaml --summary out/sim/summary.json $*"
exec build/bin/cell-controller --config config/sim.yaml --summary out/sim/summary.json "$@"

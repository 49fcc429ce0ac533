#!/usr/bin/env bash
# Install the Debian packages bincell needs (only those missing), then configure and build.
# Idempotent. Works as root or through sudo. The package list is tools/packages.txt.
#   tools/setup.sh [--no-build] [--preset NAME]
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
preset=default
build=1
while [ $# -gt 0 ]; do
  case "$1" in
    --no-build) build=0 ;;
    --preset) preset=$2; shift ;;
    *) echo "setup.sh: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done

mapfile -t wanted < <(grep -v '^\s*#' "$here/packages.txt" | sed 's/\s.*//' | grep -v '^$')
missing=()
for p in "${wanted[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup.sh: installing ${#missing[@]} missing packages: ${missing[*]}"
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "setup.sh: need root or sudo to install packages" >&2; exit 1; }
    sudo_cmd=(sudo)
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup.sh: all ${#wanted[@]} packages present"
fi

if [ "$build" -eq 1 ]; then
  cd "$root"
  case "$preset" in default) dir=build ;; *) dir=build-$preset ;; esac
  # Configured once; after that ninja re-runs CMake itself when a CMakeLists.txt changed.
  [ -f "$dir/build.ninja" ] || cmake --preset "$preset" >/dev/null
  jobs=$(nproc)
  log=$(mktemp)
  set +e
  cmake --build --preset "$preset" -j "$jobs" 2>&1 | tee "$log" | grep -v '^ninja: no work to do'
  status=${PIPESTATUS[0]}
  set -e
  if grep -q '^ninja: no work to do' "$log"; then
    echo "setup.sh: the build in $dir/ is up to date: nothing rebuilt"
  fi
  rm -f "$log"
  exit "$status"
fi

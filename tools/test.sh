#!/usr/bin/env bash
# Install what is missing, build, and run every test. Exit status non-zero on any failure.
#   tools/test.sh              Release build in build/, all tests
#   tools/test.sh --sanitize   address+undefined sanitizer build in build-asan/, all tests
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
preset=default
case "${1:-}" in
  --sanitize) preset=asan ;;
  "") ;;
  *) echo "test.sh: unknown argument $1 (use --sanitize or nothing)" >&2; exit 2 ;;
esac
start=$(date +%s)
"$here/setup.sh" --preset "$preset"
cd "$root"
# Tests that need broadcast or multicast (GigE Vision discovery, LCM udpm) are labelled netns and
# run in a private network namespace with only loopback, so nothing leaves this machine.
status=0
ctest --preset "$preset" -j "$(nproc)" --label-exclude netns || status=$?
if ctest --preset "$preset" -N --label-regex netns 2>/dev/null | grep -q 'Total Tests: [1-9]'; then
  if unshare -n true 2>/dev/null; then
    unshare -n bash -c "ip link set lo up && ip route add 224.0.0.0/4 dev lo &&
      ctest --preset $preset --label-regex netns" || status=$?
  else
    echo "test.sh: cannot create a private network namespace (unshare -n); netns tests NOT run" >&2
    status=1
  fi
fi
echo "test.sh: $(( $(date +%s) - start )) s, preset $preset, status $status"
exit $status

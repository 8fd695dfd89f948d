#!/usr/bin/env bash
# README's first command on an existing build: scripts/run-demo.sh, bounded (it exits once every mission is
# completed), on an ephemeral port. It must succeed and tell the user how to look at the plan, the robots,
# the missions and the events while it runs.
# Usage: demo_test.sh SOURCE_DIR BUILD_DIR
set -uo pipefail
src=$1 bin=$2
state=$(mktemp -d)
trap 'rm -rf "$state"' EXIT
out=$state/out
FLEETD_BUILD_DIR=$bin FLEETD_PORT=0 FLEETD_DEMO_EXIT=1 FLEETD_DEMO_DIR=$state timeout 300 "$src/scripts/run-demo.sh" >"$out" 2>&1
rc=$?
fails=0
[[ $rc == 0 ]] || { echo "FAIL: run-demo.sh exited $rc"; fails=1; }
for want in "fleetctl --server http://127.0.0.1:[0-9]* plan show" "fleetctl --server http://127.0.0.1:[0-9]* robots" \
            "mission list" "fleetctl --server http://127.0.0.1:[0-9]* events" "completed"; do
  grep -q -- "$want" "$out" && echo "ok: '$want' in the output" || { echo "FAIL: '$want' not in the output"; fails=1; }
done
[[ $fails != 0 ]] && cat "$out"
exit $fails

#!/usr/bin/env bash
# Installs, builds and runs the main job: fleetd on the embedded SQLite default with the paper's 6 x 6 world.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
scripts/install-deps.sh
# the release build of scripts/test.sh (same folder, same options: the two share their objects), but only
# the three programs the demo runs
scripts/build.sh release fleetd fleetsim fleetctl
exec scripts/run-demo.sh "$@"

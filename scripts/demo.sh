#!/usr/bin/env bash
# Installs, builds and runs the main job: fleetd on the embedded SQLite default with the paper's 6 x 6 world.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
scripts/install-deps.sh
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
scripts/build.sh build -DCMAKE_BUILD_TYPE=RelWithDebInfo
exec scripts/run-demo.sh "$@"

#!/usr/bin/env bash
# build.sh DIR [cmake options...]: configure (once) and build fleetd into DIR with ninja and ccache.
set -euo pipefail
dir=$1; shift
root=$(cd "$(dirname "$0")/.." && pwd)
jobs=${FLEETD_JOBS:-$(nproc)}
cmake -S "$root" -B "$root/$dir" -G Ninja "$@" >/dev/null
cmake --build "$root/$dir" -j "$jobs"

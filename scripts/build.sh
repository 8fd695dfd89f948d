#!/usr/bin/env bash
# build.sh DIR [cmake options...] [-- TARGET...]: configure DIR with ninja and ccache, then build the TARGETs
# (default: every target).
# build.sh release [TARGET...]: the release build, the one configuration that scripts/test.sh and
# scripts/demo.sh share (folder `build`, warnings as errors, -O2 -g1): whichever of the two runs first
# compiles the objects, the other reuses them; the demo builds only fleetd, fleetsim and fleetctl.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
jobs=${FLEETD_JOBS:-$(nproc)}
# ccache hits across clones in other folders (CI builds a fresh clone): paths relative to the tree, no cwd in -g
export CCACHE_DIR=${CCACHE_DIR:-$HOME/.cache/ccache}
export CCACHE_BASEDIR=$root CCACHE_NOHASHDIR=1 CCACHE_MAXSIZE=${CCACHE_MAXSIZE:-5G}
dir=$1; shift
options=() targets=()
if [[ "$dir" == release ]]; then
  dir=build
  # -g1: line tables are enough for stack traces, and the full debug info costs a third of the build time
  options=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DFLEETD_WERROR=ON "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -g1 -DNDEBUG")
  targets=("$@")
else
  while (($#)) && [[ "$1" != -- ]]; do options+=("$1"); shift; done
  if (($#)); then shift; targets=("$@"); fi
fi
cmake -S "$root" -B "$root/$dir" -G Ninja "${options[@]}" >/dev/null
if ((${#targets[@]})); then
  cmake --build "$root/$dir" -j "$jobs" --target "${targets[@]}"
else
  cmake --build "$root/$dir" -j "$jobs"
fi

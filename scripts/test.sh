#!/usr/bin/env bash
# Installs, builds and runs every test: the release build with warnings as errors, AddressSanitizer +
# UndefinedBehaviorSanitizer over the whole suite, ThreadSanitizer over the concurrent parts, and a run of
# each benchmark (figures printed, never asserted).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
scripts/install-deps.sh
start=$(date +%s)

echo "== the C++ layout (.clang-format; scripts/format.sh reformats)"
scripts/format.sh --check

echo "== release build (warnings are errors; the configuration scripts/demo.sh shares, scripts/build.sh)"
scripts/build.sh release
ctest --test-dir build --output-on-failure -j 2 --timeout 600

echo "== clang-tidy (.clang-tidy's checks over the product's sources, as the release build compiles them)"
scripts/tidy.sh build

echo "== AddressSanitizer + UndefinedBehaviorSanitizer"
scripts/build.sh build-asan -DCMAKE_BUILD_TYPE=Debug -DFLEETD_SANITIZE=ON -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -j 2 --timeout 900

echo "== ThreadSanitizer (every test that starts a thread: label 'threads', tests/CMakeLists.txt)"
scripts/build.sh build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DFLEETD_TSAN=ON -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1"
TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 \
  ctest --test-dir build-tsan --output-on-failure -j 2 --timeout 900 -L threads

echo "== fuzzing (libFuzzer + ASan + UBSan, clang): each target for a bounded time from its seed corpus"
scripts/build.sh build-fuzz -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
  -DFLEETD_FUZZ=ON -DBUILD_TESTING=OFF -DFLEETD_WERROR=ON -- fuzz_world_reader fuzz_mission_reader fuzz_robot_frame fuzz_router
for t in world_reader mission_reader robot_frame router; do
  work=$(mktemp -d)  # new inputs go here: the corpus in the repository stays as it is
  # a crash leaves crash-* in $work and fails the run; -max_len keeps the executions per second up
  (cd "$work" && "$root/build-fuzz/fuzz/fuzz_$t" -max_total_time="${FLEETD_FUZZ_SECONDS:-30}" -max_len=4096 \
     -print_final_stats=1 "$work" "$root/fuzz/corpus/$t" 2>&1 | grep -E "^stat::number_of_executed_units|ERROR|SUMMARY" || true)
  if ls "$work"/crash-* "$work"/leak-* "$work"/timeout-* >/dev/null 2>&1; then echo "fuzz_$t found a crash: $work"; exit 1; fi
  rm -rf "$work"
done

echo "== benchmarks (smoke run; figures only)"
build/bench/fleet-bench table5 --repeat 3 | tail -3
build/bench/fleet-bench scale --repeat 1 --max-side 20
build/bench/fleet-bench lifelong --worlds paper --loads 50 125 --minutes 10  # exits 1 if a merged plan fails the validator

echo "== the main job (README's first command), bounded: fleetd + fleetsim + Case 2 delivery until completed"
FLEETD_PORT=0 FLEETD_DEMO_EXIT=1 FLEETD_DEMO_DIR="$root/build/demo" \
  timeout 180 scripts/run-demo.sh | tail -8

echo "== all tests passed in $(( $(date +%s) - start )) s"

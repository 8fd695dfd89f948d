#!/usr/bin/env bash
# Runs clang-tidy 14 with .clang-tidy's checks over the product's sources (core, storage, api, server,
# clients; not tests, benchmarks or fuzz targets), as a configured build compiles them (its
# compile_commands.json). Exits 1 on any finding. Usage: scripts/tidy.sh [build-dir]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
[[ -f "$build/compile_commands.json" ]] || { echo "tidy: no $build/compile_commands.json (configure first)"; exit 2; }
mapfile -t files < <(python3 - "$build/compile_commands.json" "$root" <<'PY'
import json, re, sys
root = sys.argv[2].rstrip("/")
mine = re.compile(re.escape(root) + r"/(core|storage|api|server|clients)/")
print("\n".join(sorted({e["file"] for e in json.load(open(sys.argv[1])) if mine.match(e["file"])})))
PY
)
out=$(mktemp)
trap 'rm -f "$out"' EXIT
# gcc's flags that clang does not know (-Wno-maybe-uninitialized) are not findings
if printf '%s\n' "${files[@]}" | xargs -P "$(nproc)" -n 4 clang-tidy -p "$build" --quiet \
     --extra-arg=-Wno-unknown-warning-option >"$out" 2>&1; then
  echo "clang-tidy: ${#files[@]} files, no finding"
else
  grep -E "(warning|error):" -A3 "$out" || cat "$out"
  echo "clang-tidy found something in the files above (.clang-tidy lists the checks)"
  exit 1
fi

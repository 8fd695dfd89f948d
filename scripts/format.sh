#!/usr/bin/env bash
# Formats the tree's C++ with .clang-format (clang-format 14), or with --check only says which files differ
# (and exits 1): the test command runs the check.
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files '*.cpp' '*.hpp' '*.h' 2>/dev/null || find . -path ./build\* -prune -o \( -name '*.cpp' -o -name '*.hpp' \) -print)
if [[ "${1:-}" == "--check" ]]; then
  clang-format --dry-run -Werror --style=file "${files[@]}"
  echo "clang-format: ${#files[@]} files follow .clang-format"
else
  clang-format -i --style=file "${files[@]}"
fi

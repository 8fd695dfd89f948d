#!/bin/sh
# End-to-end test of fleetctl's commands and exit codes (0 ok, 2 input error, 3 cannot plan, 4 invalid plan).
# Usage: fleetctl_test.sh FLEETCTL SOURCE_DIR [planning]
set -u
F=$1
SRC=$2
PLANNING=${3:-}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fails=0

expect() {  # expect CODE DESCRIPTION -- command...
  want=$1; what=$2; shift 3
  "$@" >"$T/out" 2>"$T/err"
  got=$?
  if [ "$got" != "$want" ]; then
    echo "FAIL: $what: exit $got, expected $want"; cat "$T/err"; fails=$((fails + 1))
  else
    echo "ok: $what"
  fi
}
contains() {  # contains FILE TEXT DESCRIPTION
  if grep -q -- "$2" "$1"; then echo "ok: $3"; else echo "FAIL: $3: '$2' not in output"; cat "$1"; fails=$((fails + 1)); fi
}

W=$SRC/config/worlds/paper-6x6.json
M=$SRC/config/missions/case2-1.json

expect 0 "help" -- "$F" --help
expect 2 "no subcommand" -- "$F"
expect 2 "unknown generator" -- "$F" world generate moon
for kind in paper intersection charging; do
  expect 0 "generate $kind" -- "$F" world generate $kind --out "$T/$kind.json"
  expect 0 "check $kind" -- "$F" world check "$T/$kind.json"
done
cmp -s "$T/paper.json" "$W" || { echo "FAIL: config/worlds/paper-6x6.json differs from 'world generate paper'"; fails=$((fails + 1)); }
"$F" world check "$W" >"$T/out"
contains "$T/out" "connections 204" "paper world counts"
expect 0 "generate grid" -- "$F" world generate grid --stems-x 20 --stems-y 10 --robots 50 --seed 9 --out "$T/grid.json"
"$F" world generate grid --stems-x 20 --stems-y 10 --robots 50 --seed 9 >"$T/grid2.json"
cmp -s "$T/grid.json" "$T/grid2.json" || { echo "FAIL: grid generation is not deterministic"; fails=$((fails + 1)); }
expect 2 "grid with more robots than leaves" -- "$F" world generate grid --stems-x 1 --stems-y 1 --leaves 2 --robots 3
sed 's/"distance":3.34}/"distance":-1}/' "$W" >"$T/bad.json"
expect 2 "check rejects a bad world" -- "$F" world check "$T/bad.json"
contains "$T/err" "bad_distance" "error names the rule"
contains "$T/err" "connections\[0\].distance" "error names the path"
expect 2 "check a missing file" -- "$F" world check "$T/none.json"

if [ "$PLANNING" = planning ]; then
  expect 0 "plan case 2-1" -- "$F" plan --world "$W" --missions "$M"
  cp "$T/out" "$T/plan.txt"
  contains "$T/plan.txt" "pick_up" "plan text has pick-ups"
  expect 0 "validate the plan" -- "$F" validate --world "$W" --missions "$M" --plan "$T/plan.txt"
  contains "$T/out" "valid" "validator says valid"
  expect 0 "plan --json" -- "$F" plan --world "$W" --missions "$M" --json --planner flat
  cp "$T/out" "$T/plan.json"
  expect 0 "validate plan JSON" -- "$F" validate --world "$W" --missions "$M" --plan "$T/plan.json"
  # drop the first action: robots jump, or missions are not reached
  sed 1d "$T/plan.txt" >"$T/broken.txt"
  expect 4 "validate a broken plan" -- "$F" validate --world "$W" --missions "$M" --plan "$T/broken.txt"
  echo "not a plan" >"$T/garbage.txt"
  expect 2 "validate garbage" -- "$F" validate --world "$W" --missions "$M" --plan "$T/garbage.txt"
  echo '[{"type":"delivery","object":"tea","target":"corridor101"}]' >"$T/tea.json"
  expect 3 "plan an impossible mission" -- "$F" plan --world "$W" --missions "$T/tea.json"
  contains "$T/err" "tea" "failure names the object"
  echo '[{"type":"delivery","object":"water"}]' >"$T/nottarget.json"
  expect 2 "plan with a bad mission file" -- "$F" plan --world "$W" --missions "$T/nottarget.json"
  contains "$T/err" "missions\[0\].target" "mission error names the path"
  expect 0 "pddl" -- "$F" pddl --world "$W" --missions "$M" --out "$T/pddl"
  for f in coarse-domain coarse-problem flat-domain flat-problem fine-group-1-domain fine-group-1-problem; do
    [ -s "$T/pddl/$f.pddl" ] || { echo "FAIL: pddl did not write $f.pddl"; fails=$((fails + 1)); }
  done
  for f in coarse-plan fine-group-1-plan plan; do
    [ -s "$T/pddl/$f.txt" ] || { echo "FAIL: pddl did not write $f.txt"; fails=$((fails + 1)); }
  done
  contains "$T/pddl/coarse-plan.txt" "(delivery_complete area21 water)" "the coarse plan has the delivery markers"
  if grep -h -A1 "(:goal (and$" "$T/pddl"/*-problem.pddl | grep -qx "  ))"; then
    echo "FAIL: a problem has an empty goal (:goal (and ))"; fails=$((fails + 1))
  else
    echo "ok: no problem has an empty goal"
  fi
  # POPF's stdout: progress lines that are not comments before the plan lines
  { echo "Number of literals: 52"; echo "Constructing lookup tables: [10%] [100%]"; echo "b (3.000 | 10.000)"
    echo ";;;; Solution Found"; cat "$T/plan.txt"; } >"$T/popf.txt"
  expect 0 "validate POPF-style output" -- "$F" validate --world "$W" --missions "$M" --plan "$T/popf.txt"
fi

[ "$fails" = 0 ] && echo "all fleetctl checks passed" || echo "$fails fleetctl check(s) failed"
[ "$fails" = 0 ]

#!/bin/sh
# End to end on loopback: the real fleetd, fleetsim's robots and fleetctl. Every run is bounded in time.
# Usage: fleetsim_test.sh FLEETD FLEETSIM FLEETCTL SOURCE_DIR
set -u
FLEETD=$1
SIM=$2
CTL=$3
SRC=$4
T=$(mktemp -d)
FPID=
fails=0
cleanup() {
  if [ -n "$FPID" ]; then kill "$FPID" 2>/dev/null; wait "$FPID" 2>/dev/null; fi
  rm -rf "$T"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

say() { echo "$@"; }
fail() { say "FAIL: $1"; fails=$((fails + 1)); }
expect() {  # expect CODE DESCRIPTION -- command...
  want=$1; what=$2; shift 3
  timeout 120 "$@" >"$T/out" 2>"$T/err"
  got=$?
  if [ "$got" != "$want" ]; then
    fail "$what: exit $got, expected $want"; tail -20 "$T/out"; tail -20 "$T/err"
  else
    say "ok: $what"
  fi
}
contains() {  # contains FILE TEXT DESCRIPTION
  if grep -q -- "$2" "$1"; then say "ok: $3"; else fail "$3: '$2' not in output"; tail -20 "$1"; fi
}
lacks() {  # lacks FILE TEXT DESCRIPTION
  if grep -q -- "$2" "$1"; then fail "$3: '$2' in output"; grep -- "$2" "$1" | head; else say "ok: $3"; fi
}

# start_fleetd NAME WORLD [HEARTBEAT_MS [PORT]]: a fresh fleetd on 127.0.0.1, an ephemeral port, its own database
start_fleetd() {
  stop_fleetd
  mkdir -p "$T/$1"
  "$FLEETD" --listen 127.0.0.1 --insecure-no-auth --port "${4:-0}" --db "$T/$1/fleetd.db" --world "$2" --log-level info \
    --heartbeat-timeout-ms "${3:-5000}" >"$T/$1/fleetd.log" 2>&1 &
  FPID=$!
  PORT=
  i=0
  while [ $i -lt 100 ]; do
    PORT=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9][0-9]*\).*/\1/p' "$T/$1/fleetd.log" 2>/dev/null | head -n 1)
    [ -n "$PORT" ] && break
    kill -0 "$FPID" 2>/dev/null || break
    sleep 0.1
    i=$((i + 1))
  done
  if [ -z "$PORT" ]; then
    say "FAIL: fleetd did not start"; cat "$T/$1/fleetd.log"; exit 1
  fi
  URL=http://127.0.0.1:$PORT
  export FLEETD_URL=$URL
  say "fleetd ($1) on $URL"
}
stop_fleetd() {
  if [ -n "$FPID" ]; then
    kill "$FPID" 2>/dev/null
    i=0
    while kill -0 "$FPID" 2>/dev/null && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
    kill -9 "$FPID" 2>/dev/null
    wait "$FPID" 2>/dev/null
    FPID=
  fi
}
# sim_ok DESCRIPTION fleetsim-args...: completes every mission, with no two robots in one place
sim_ok() {
  what=$1; shift
  expect 0 "$what" -- "$SIM" --until-complete --timeout 60 --timeline "$T/timeline.jsonl" "$@"
  cat "$T/out" "$T/err" >"$T/all"
  lacks "$T/all" "SAFETY VIOLATION" "$what: no safety violation"
  contains "$T/err" "no two robots were in one place" "$what: fleetsim's occupancy check ran"
  contains "$T/err" "missions completed" "$what: every mission completed"
}

PAPER=$SRC/config/worlds/paper-6x6.json
CASE=$SRC/config/missions/case2-1.json

# ---- no fleetd
expect 0 "fleetsim --help" -- "$SIM" --help
contains "$T/out" "SAFETY VIOLATION" "help explains the safety check"
expect 2 "fleetsim bad flag" -- "$SIM" --block robot1
expect 2 "fleetd unknown flag (a usage error, like a bad configuration)" -- "$FLEETD" --no-such-flag
expect 5 "fleetctl: fleetd unreachable" -- "$CTL" --server http://127.0.0.1:1 mission list
contains "$T/err" "cannot reach fleetd at http://127.0.0.1:1: connection refused" "unreachable message"
expect 5 "fleetctl: unreachable via FLEETD_URL" -- env FLEETD_URL=http://127.0.0.1:1 "$CTL" robots
expect 5 "fleetsim: fleetd unreachable" -- "$SIM" --server http://127.0.0.1:1 --timeout 10
contains "$T/err" "cannot reach fleetd at http://127.0.0.1:1: connection refused" "fleetsim unreachable message"
expect 2 "fleetctl: bad --server" -- "$CTL" --server ftp://x mission list

# ---- Case 2 instance 1 on the paper's world
start_fleetd case2 "$PAPER"
expect 0 "robots" -- "$CTL" robots
contains "$T/out" "robot3" "robots lists the world's robots"
expect 2 "mission show unknown (404)" -- "$CTL" mission show nope
contains "$T/err" "not_found" "server error code printed"
expect 2 "submit an unknown object (400)" -- "$CTL" mission submit --type delivery --object tea --target corridor2101
contains "$T/err" "field: object" "server error field printed"
expect 2 "fleetsim: robot fleetd lacks" -- "$SIM" --robots robot9 --timeout 10
expect 0 "world export" -- "$CTL" world export --out "$T/exported.json"
expect 0 "exported world checks" -- "$CTL" world check "$T/exported.json"
expect 0 "submit case 2-1" -- "$CTL" mission submit "$CASE"
contains "$T/out" "deliver-water queued" "submit prints ids and status"
sim_ok "case 2-1 completes" --speedup 50
expect 0 "mission list --status completed" -- "$CTL" mission list --status completed
contains "$T/out" "3 mission(s)" "three missions completed"
expect 0 "plan show" -- "$CTL" plan show
contains "$T/out" "pick_up" "plan table has pick-ups"
expect 0 "plan show --pddl" -- "$CTL" plan show --pddl
contains "$T/out" "(goto_place robot1" "plan text"
expect 0 "mission watch of the three ids (all done)" -- "$CTL" mission watch deliver-water deliver-drink deliver-coffee --timeout 10
contains "$T/out" "3 of 3 mission(s) completed" "watch summary"
contains "$T/out" "deliver-water  *completed  robot robot" "watch names the robot each mission was given"
expect 0 "mission watch without ids, nothing open" -- "$CTL" mission watch --timeout 10
contains "$T/out" "no mission is open" "an id-less watch follows open missions only"
expect 0 "mission list" -- "$CTL" mission list
lacks "$T/out" "deliver-water  *delivery  *- " "mission list shows the assigned robot"
expect 0 "events (snapshot)" -- "$CTL" events --timeout 1
contains "$T/out" "snapshot: world paper-6x6" "event stream snapshot"
expect 2 "events with a bad kind (400)" -- "$CTL" events --kinds nonsense --timeout 1

# ---- the same with robot1's path blocked at 30%, robot3 late and noisy speeds
start_fleetd blocked "$PAPER"
expect 0 "submit case 2-1 (blocked run)" -- "$CTL" mission submit "$CASE"
sim_ok "case 2-1 with robot1 blocked completes by a detour" --speedup 50 --block robot1@30% --delay robot3=4 --noise 0.2 --seed 3
contains "$T/out" " blocked " "fleetsim reported the block"
grep -q '"event":"blocked"' "$T/timeline.jsonl" && say "ok: timeline has the block" || fail "timeline lacks the block"
# the re-plan event (stored with every other event): a group re-plan of robot1's group only
sqlite3 "$T/blocked/fleetd.db" "select payload from events where kind = 'replan'" >"$T/replan-events.txt" 2>&1
grep -q '"scope":"group"' "$T/replan-events.txt" && say "ok: a group re-plan" || fail "no group re-plan event: $(head -c 400 "$T/replan-events.txt")"
grep -q '"replanned_robots":\["robot1"\]' "$T/replan-events.txt" && say "ok: only robot1's group re-planned" \
  || fail "the re-plan was not only robot1's group: $(head -c 400 "$T/replan-events.txt")"

# ---- one robot broken down at 40%: the others take over
start_fleetd breakdown "$PAPER"
expect 0 "submit case 2-1 (breakdown run)" -- "$CTL" mission submit "$CASE"
sim_ok "case 2-1 with robot2 broken down completes" --speedup 50 --break robot2@40%
contains "$T/out" "breakdown" "fleetsim reported the breakdown"
sqlite3 "$T/breakdown/fleetd.db" "select payload from events where kind = 'replan'" >"$T/replan-events.txt" 2>&1
grep -q '"scope":"fleet"' "$T/replan-events.txt" && say "ok: a fleet re-plan" || fail "no fleet re-plan event: $(head -c 400 "$T/replan-events.txt")"

# ---- the same failures from scenario files (a connection blocked at a sim time; a breakdown), 4 threads
for sc in case2-1-corridor-blocked case2-1-robot2-breakdown; do
  start_fleetd "$sc" "$PAPER"
  expect 0 "submit case 2-1 ($sc)" -- "$CTL" mission submit "$CASE"
  sim_ok "scenario $sc completes" --scenario "$SRC/clients/fleetsim/scenarios/$sc.json" --threads 4
done
contains "$T/out" "breakdown" "the scenario's breakdown happened"

# ---- fleetsim's own check catches what fleetd cannot see: robot3 parked on robot1's way (fleetsim's world
# file has it there, fleetd's has it elsewhere; robot3 is not simulated, so it stays put). The place is where
# the plan fleetd made sends robot1 (or robot2) first, so the check does not depend on the route chosen.
start_fleetd violation "$PAPER"
expect 0 "submit case 2-1 (violation run)" -- "$CTL" mission submit "$CASE"
expect 0 "the violation run's plan" -- "$CTL" plan show --json --wait 30
cp "$T/out" "$T/violation-plan.json"
WAY=$(python3 -c '
import json, sys
plan = json.load(open(sys.argv[1]))
moves = {r["robot"]: [a["args"]["to"] for a in r["actions"] if a.get("action") == "goto_place"] for r in plan["robots"]}
print((moves.get("robot1") or moves.get("robot2") or ["none"])[0])' "$T/violation-plan.json")
say "robot3 parked on $WAY in fleetsim's world"
sed "s/\"place\":\"corridor802\",\"status\"/\"place\":\"$WAY\",\"status\"/" "$PAPER" >"$T/shifted.json"
grep -q "\"place\":\"$WAY\",\"status\"" "$T/shifted.json" || fail "robot3 could not be moved to '$WAY' in fleetsim's world"
expect 4 "a robot driven into a parked one is a safety violation (exit 4)" -- \
  "$SIM" --speedup 50 --robots robot1,robot2 --world "$T/shifted.json" --timeout 5
contains "$T/out" "SAFETY VIOLATION" "violation printed"
contains "$T/out" "robot[12] moves into $WAY .* while robot3 is there" "violation names the robot, the place and the parked robot"

# ---- fleetd restarted mid-mission on the same port and database: the robots reconnect, get their state
# back, and the missions complete
start_fleetd restart "$PAPER"
expect 0 "submit case 2-1 (restart run)" -- "$CTL" mission submit "$CASE"
timeout 90 "$SIM" -q --speedup 10 --until-complete --timeout 60 >"$T/restart.out" 2>"$T/restart.err" &
SPID=$!
sleep 3
start_fleetd restart "$PAPER" 5000 "$PORT"
wait "$SPID"
rc=$?
[ "$rc" = 0 ] && say "ok: case 2-1 completes across a fleetd restart" || { fail "restart run: fleetsim exit $rc"; tail -20 "$T/restart.err"; }
cat "$T/restart.out" "$T/restart.err" >"$T/all"
lacks "$T/all" "SAFETY VIOLATION" "restart run: no safety violation"
contains "$T/restart.err" "reconnecting" "restart run: the robots reconnected"

# ---- the intersection scenario
start_fleetd intersection "$SRC/config/worlds/intersection.json"
expect 0 "submit the intersection missions" -- "$CTL" mission submit "$SRC/config/missions/intersection.json"
sim_ok "intersection completes" --speedup 20
start_fleetd intersection-late "$SRC/config/worlds/intersection.json"
expect 0 "submit the intersection missions (robot1 late)" -- "$CTL" mission submit "$SRC/config/missions/intersection.json"
sim_ok "intersection with robot1 late completes" --speedup 20 --delay robot1=5

# ---- the charging scenarios
for c in short long; do
  start_fleetd "charging-$c" "$SRC/config/worlds/charging.json"
  expect 0 "submit charging-$c" -- "$CTL" mission submit "$SRC/config/missions/charging-$c.json"
  sim_ok "charging-$c completes" --speedup 50
done

# ---- a lost robot (its fleetsim killed) is treated as a breakdown after the heartbeat timeout, and the
# others complete every mission (FLEETSIM_TEST_LOST=0 leaves it out).
if [ "${FLEETSIM_TEST_LOST:-1}" = 1 ]; then
  start_fleetd lost "$PAPER" 1000
  # robot2 connects before the missions are planned: a round gives nothing to a robot that has never
  # connected once others have, and robot2 must have work when it is lost
  timeout -s KILL 3 "$SIM" -q --speedup 20 --robots robot2 >"$T/lost-robot2.out" 2>&1 &
  LPID=$!
  i=0
  until curl -s "$URL/metrics" | grep -q '^fleetd_robots_connected 1'; do
    i=$((i + 1)); [ $i -gt 100 ] && { fail "robot2 did not connect"; break; }; sleep 0.05
  done
  expect 0 "submit case 2-1 (lost robot run)" -- "$CTL" mission submit "$CASE"
  # the others complete every mission they still can: not one that robot2 holds the way to (lost during a
  # move, it may be in either place, and both are closed; with a load on board, that load's delivery may
  # have no way left) and such a mission fails with a reason that names robot2
  timeout 120 "$SIM" --until-complete --timeout 60 --speedup 20 --robots robot1,robot3 >"$T/out" 2>"$T/err"
  got=$?
  cat "$T/out" "$T/err" >"$T/all"
  lacks "$T/all" "SAFETY VIOLATION" "lost robot run: no safety violation"
  contains "$T/err" "no two robots were in one place" "lost robot run: fleetsim's occupancy check ran"
  "$CTL" mission list >"$T/lost-missions.txt" 2>&1
  if [ "$got" = 0 ]; then
    say "ok: lost robot run: every mission completed"
  elif [ "$got" = 3 ] && ! grep -v -e completed -e '^ID' -e 'mission(s)' "$T/lost-missions.txt" | grep -v -q "failed.*robot2"; then
    say "ok: lost robot run: every mission completed but those robot2 stands in the way of (their reasons name it)"
  else
    fail "lost robot run: fleetsim exit $got: $(cat "$T/lost-missions.txt")"
  fi
  wait "$LPID" 2>/dev/null
  sqlite3 "$T/lost/fleetd.db" "select payload from events where kind = 'replan'" >"$T/replan-events.txt" 2>&1
  grep -q '"scope":"fleet"' "$T/replan-events.txt" && grep -q 'robot2' "$T/replan-events.txt" \
    && say "ok: the lost robot made a fleet re-plan" || fail "no fleet re-plan for the lost robot: $(head -c 400 "$T/replan-events.txt")"
else
  say "skipped: lost robot (set FLEETSIM_TEST_LOST=1 once fleetd re-plans on a lost robot)"
fi

# ---- beside a real robot: robot2 is driven by another process, as a real robot would be; this fleetsim
# simulates robot1 and robot3 and follows robot2 through fleetd's events (not taken as parked)
start_fleetd beside "$PAPER"
expect 0 "submit case 2-1 (beside a real robot)" -- "$CTL" mission submit "$CASE"
timeout 120 "$SIM" -q --speedup 20 --robots robot2 >"$T/real-robot2.out" 2>&1 &
RPID=$!
sim_ok "case 2-1 with robot2 in another process completes" --speedup 20 --robots robot1,robot3
contains "$T/err" "following 1 robot" "fleetsim follows the robot it does not simulate"
kill "$RPID" 2>/dev/null
wait "$RPID" 2>/dev/null

stop_fleetd
[ "$fails" = 0 ] && echo "all fleetsim end-to-end checks passed" || echo "$fails fleetsim end-to-end check(s) failed"
[ "$fails" = 0 ]

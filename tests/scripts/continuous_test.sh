#!/bin/sh
# Continuous operation end to end (issue 11): the real fleetd (arrivals: incremental, the default), fleetsim's
# eight robots on the paper's world, and sixteen deliveries submitted one by one while the robots work.
# Checks: every mission completes; fleetsim's occupancy check finds no two robots in one place; no drain
# (fleetd_replans_total{scope="drain"} stays 0) and the arrivals were planned into the running plan; each
# delivery's object was picked up exactly once. Then the same stream with arrivals: drain, for the record
# (its figures are printed, not checked). Bounded: every wait has a timeout.
# Usage: continuous_test.sh FLEETD FLEETSIM FLEETCTL SOURCE_DIR
set -u
FLEETD=$1
SIM=$2
CTL=$3
SRC=$4
T=$(mktemp -d)
FPID=
SPID=
fails=0
cleanup() {
  [ -n "$SPID" ] && kill "$SPID" 2>/dev/null
  [ -n "$FPID" ] && kill "$FPID" 2>/dev/null
  wait 2>/dev/null
  rm -rf "$T"
}
trap cleanup EXIT
trap 'exit 1' INT TERM
say() { echo "$@"; }
fail() { say "FAIL: $1"; fails=$((fails + 1)); }

WORLD=$SRC/config/worlds/paper-6x6-8-robots.json
STREAM=$SRC/config/missions/stream-16.json
N=16

# run MODE: fleetd with --arrivals MODE, fleetsim, the stream; leaves $T/$MODE/{fleetd.db,metrics,sim.*}
run() {
  mode=$1
  mkdir -p "$T/$mode"
  "$FLEETD" --listen 127.0.0.1 --insecure-no-auth --port 0 --db "$T/$mode/fleetd.db" --world "$WORLD" \
    --arrivals "$mode" --log-level info >"$T/$mode/fleetd.log" 2>&1 &
  FPID=$!
  PORT=
  i=0
  while [ $i -lt 100 ] && [ -z "$PORT" ]; do
    PORT=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9][0-9]*\).*/\1/p' "$T/$mode/fleetd.log" 2>/dev/null | head -n 1)
    [ -z "$PORT" ] && sleep 0.1
    i=$((i + 1))
  done
  [ -n "$PORT" ] || { say "FAIL: fleetd did not start"; cat "$T/$mode/fleetd.log"; exit 1; }
  export FLEETD_URL=http://127.0.0.1:$PORT
  "$SIM" -q --speedup 20 --timeout 240 --timeline "$T/$mode/timeline.jsonl" >"$T/$mode/sim.out" 2>"$T/$mode/sim.err" &
  SPID=$!
  # wait until the eight robots are connected
  i=0
  while [ $i -lt 100 ]; do
    up=$(curl -s "$FLEETD_URL/metrics" | sed -n 's/^fleetd_robots_connected \([0-9]*\).*/\1/p')
    [ "${up:-0}" -ge 8 ] && break
    sleep 0.1
    i=$((i + 1))
  done
  # the stream: one mission at a time, about half a second apart (10 sim seconds), while the robots work
  k=0
  while [ $k -lt $N ]; do
    python3 -c "import json,sys; print(json.dumps(json.load(open(sys.argv[1]))[int(sys.argv[2])]))" "$STREAM" "$k" >"$T/one.json"
    "$CTL" mission submit "$T/one.json" >/dev/null 2>"$T/submit.err" || { fail "$mode: submit $k"; cat "$T/submit.err"; }
    sleep 0.5
    k=$((k + 1))
  done
  # every mission ends (bounded)
  i=0
  while [ $i -lt 1800 ]; do
    # both counts from one answer: read apart, a mission completing between them left the count stale
    counts=$(curl -s "$FLEETD_URL/api/v1/missions?limit=100" | python3 -c "
import json, sys
ms = json.load(sys.stdin)['missions']
print(sum(m['status'] == 'completed' for m in ms), sum(m['status'] in ('completed', 'failed', 'cancelled') for m in ms))" 2>/dev/null)
    done_n=${counts% *}
    ended=${counts#* }
    [ "${ended:-0}" -ge $N ] && break
    sleep 0.1
    i=$((i + 1))
  done
  curl -s "$FLEETD_URL/metrics" >"$T/$mode/metrics"
  curl -s "$FLEETD_URL/api/v1/missions?limit=100" | python3 -c "
import json, sys
for m in json.load(sys.stdin)['missions']:
    if m['status'] != 'completed': print('  ' + m['status'] + ':', m['id'], '-', m.get('reason', ''))" >"$T/$mode/failed.txt"
  kill -INT "$SPID" 2>/dev/null
  wait "$SPID"
  SPID=
  kill "$FPID" 2>/dev/null
  wait "$FPID"
  FPID=
  say "$mode: $done_n of $N missions completed"
}

# ---- incremental (the default)
run incremental
[ "$done_n" = $N ] && say "ok: every mission completed" || { fail "incremental: $done_n of $N missions completed"; cat "$T/incremental/failed.txt"; }
if grep -q "SAFETY VIOLATION" "$T/incremental/sim.out" "$T/incremental/sim.err"; then
  fail "incremental: fleetsim saw a safety violation"; grep "SAFETY" "$T/incremental/sim.out" | head
else
  say "ok: no safety violation"
fi
grep -q "no two robots were in one place" "$T/incremental/sim.err" && say "ok: fleetsim's occupancy check ran" \
  || { fail "incremental: fleetsim's occupancy check did not report"; tail -20 "$T/incremental/sim.err"; }
if grep -q 'fleetd_replans_total{scope="drain"} [1-9]' "$T/incremental/metrics"; then
  fail "incremental: the fleet was drained: $(grep fleetd_replans_total "$T/incremental/metrics")"
else
  say "ok: no drain"
fi
grep -q 'fleetd_replans_total{scope="incremental"} [1-9]' "$T/incremental/metrics" \
  && say "ok: arrivals were planned into the running plan" \
  || fail "incremental: no incremental re-plan: $(grep fleetd_replans_total "$T/incremental/metrics")"
sqlite3 "$T/incremental/fleetd.db" "select payload from events where kind = 'action_completed'" >"$T/completed.txt"
python3 - "$T/completed.txt" $N <<'EOF' && say "ok: each delivery's object was picked up once" || fail "incremental: pick-ups per delivery"
import json, sys
picks = {}
for line in open(sys.argv[1]):
    e = json.loads(line)
    if e.get("action") == "pick_up":
        picks[e.get("mission")] = picks.get(e.get("mission"), 0) + 1
n = int(sys.argv[2])
bad = {m: c for m, c in picks.items() if c != 1}
if len(picks) != n or bad:
    print("pick-ups per mission:", picks)
    sys.exit(1)
EOF

# ---- drain, for the record
run drain
say "drain: $(grep '^fleetd_replans_total' "$T/drain/metrics" | tr '\n' ' ')"
cat "$T/drain/failed.txt"

[ "$fails" = 0 ] && echo "all continuous operation checks passed" || echo "$fails continuous operation check(s) failed"
[ "$fails" = 0 ]

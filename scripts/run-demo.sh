#!/usr/bin/env bash
# The main job, on an existing build: fleetd on the embedded SQLite default with the paper's 6 x 6 world,
# fleetsim driving the paper's three robots (20x faster than real time), and Case 2 instance 1's delivery
# submitted; progress is printed until every mission is completed. fleetd then keeps running (Ctrl-C stops
# it) so that the robots, missions and plan can be looked at:
#   build/clients/fleetctl --server http://127.0.0.1:8080 mission list | plan show | robots | events
# FLEETD_DEMO_EXIT=1 stops everything once the missions are completed (used by the tests); FLEETD_PORT=0 takes
# an ephemeral port; FLEETD_BUILD_DIR (default build) is where the programs are.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
port=${FLEETD_PORT:-8080}
url="http://127.0.0.1:$port"
state=${FLEETD_DEMO_DIR:-$root/var/demo}
mkdir -p "$state"
rm -f "$state"/fleetd.db*
bin=${FLEETD_BUILD_DIR:-build}
fleetd=$bin/server/fleetd
fleetctl=$bin/clients/fleetctl
fleetsim=$bin/clients/fleetsim
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT INT TERM

"$fleetd" --listen 127.0.0.1 --port "$port" --insecure-no-auth --db "$state/fleetd.db" --world config/worlds/paper-6x6.json \
  --log-level info >"$state/fleetd.log" 2>&1 &
pids+=($!)
if [[ "$port" == 0 ]]; then  # an ephemeral port (the tests): read it from fleetd's "listening on" line
  for _ in $(seq 300); do
    port=$(sed -n 's/.*fleetd listening on [^ ]*:\([0-9][0-9]*\) .*/\1/p' "$state/fleetd.log" | head -1)
    [[ -n "$port" ]] && break; sleep 0.1
  done
  url="http://127.0.0.1:${port:-0}"
fi
for _ in $(seq 300); do curl -fs "$url/healthz" >/dev/null 2>&1 && break; sleep 0.1; done
curl -fs "$url/healthz" >/dev/null || { echo "fleetd did not start; see $state/fleetd.log"; cat "$state/fleetd.log"; exit 1; }
echo "fleetd is up at $url (log: $state/fleetd.log)"
cat <<TIPS
While it runs, look from another terminal (commands to copy, from $root):
  $fleetctl --server $url plan show        # the plan: one table per robot
  $fleetctl --server $url robots           # the robots: status, place, current action
  $fleetctl --server $url mission list     # the missions and their status
  $fleetctl --server $url events           # the event stream, one line per event (Ctrl-C stops)
  curl -s $url/metrics | grep '^fleetd_'   # the metrics
  tail -f $state/fleetd.log                # fleetd's log
TIPS

"$fleetsim" --server "$url" --speedup 20 >"$state/fleetsim.log" 2>&1 &
pids+=($!)
sleep 1
echo "submitting Case 2 instance 1 (water, drink, coffee)"
"$fleetctl" --server "$url" mission submit config/missions/case2-1.json
"$fleetctl" --server "$url" mission watch
"$fleetctl" --server "$url" plan show || true
if [[ "${FLEETD_DEMO_EXIT:-0}" == 1 ]]; then exit 0; fi
echo "every mission is completed; fleetd keeps running at $url (Ctrl-C stops it)"
wait "${pids[0]}"

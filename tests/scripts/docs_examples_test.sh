#!/usr/bin/env bash
# The command examples of the docs, run: every ```sh block right after a line `<!-- docs-test: run -->` (or
# `<!-- docs-test: run with-fleetd -->`, which first starts a fleetd of its own with the paper's world) in
# README.md and docs/*.md. So an example that stops working fails this test instead of a newcomer.
#
# Each line of a block is one command, run from the source folder, and must exit 0 (or the code a trailing
# `# exit N` gives); a trailing `# expect "TEXT"` also wants TEXT in what it printed. A line ending in `&` runs in
# the background until the block is done. Rewritten on the
# way: `build/` is the build folder; `fleetd`, `fleetctl`, `fleetsim` at the start of a line are the built ones;
# http://127.0.0.1:8080 is the test's fleetd (on a port the test picks); `build/server/fleetd` runs with
# FLEETD_PORT=0 and its database in a temporary folder; /tmp/ is that folder. Lines running benchmarks
# (build/bench/) are skipped: scripts/test.sh runs them in its benchmark stage.
# Usage: docs_examples_test.sh SOURCE_DIR BUILD_DIR
set -uo pipefail
src=$1 bin=$2
T=$(mktemp -d)
pids=()
# stop_pid PID: a background line's subshell and what it started (nothing may outlive its block)
stop_pid() {
  pkill -TERM -P "$1" 2>/dev/null
  kill "$1" 2>/dev/null
}
cleanup() {
  for p in "${pids[@]}"; do stop_pid "$p"; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null; done
  rm -rf "$T"
}
trap cleanup EXIT
fails=0 passes=0
ok() { echo "ok: $1"; passes=$((passes + 1)); }
fail() { echo "FAIL: $1"; fails=$((fails + 1)); }
mkdir -p "$T/bin"
ln -s "$bin/clients/fleetctl" "$T/bin/fleetctl"
ln -s "$bin/clients/fleetsim" "$T/bin/fleetsim"
export PATH="$T/bin:$PATH"

# wait_port LOG: the port of the fleetd whose log is LOG
wait_port() {
  local i
  for i in $(seq 1 300); do
    port=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9][0-9]*\).*/\1/p' "$1" 2>/dev/null | head -n 1)
    [[ -n "$port" ]] && { echo "$port"; return 0; }
    sleep 0.1
  done
  return 1
}

url=http://127.0.0.1:8080
run_line() {  # run_line FILE LINE
  local file=$1 line=$2 want=0 cmd bg=0 expect=
  [[ "$line" =~ \#\ exit\ ([0-9]+) ]] && want=${BASH_REMATCH[1]}
  [[ "$line" =~ \#\ expect\ \"([^\"]*)\" ]] && expect=${BASH_REMATCH[1]}
  cmd=$(sed -E 's/[[:space:]]+#.*$//' <<<"$line")
  [[ -z "${cmd// /}" || "$cmd" == \#* ]] && return
  [[ "$cmd" == build/bench/* ]] && { echo "skipped (benchmark): $cmd"; return; }
  [[ "$cmd" == *'&' ]] && { bg=1; cmd=${cmd%&}; }
  cmd=${cmd//http:\/\/127.0.0.1:8080/$url}
  cmd=${cmd//\/tmp\//$T/}
  [[ "$cmd" == fleetd\ * ]] && cmd="build/server/$cmd"
  if [[ "$cmd" == build/server/fleetd* ]]; then
    n=$((n + 1))
    cmd="FLEETD_PORT=0 FLEETD_DB_PATH=$T/docs-$n.db ${cmd/build\//$bin/}"
    (cd "$src" && eval "exec env $cmd") >"$T/fleetd-$n.log" 2>&1 &  # $! is fleetd itself
    pids+=($!)
    if port=$(wait_port "$T/fleetd-$n.log"); then
      url=http://127.0.0.1:$port
      ok "$file: started: $line (on $url)"
    else
      fail "$file: fleetd did not start: $line"; cat "$T/fleetd-$n.log"
    fi
    return
  fi
  cmd=${cmd//build\//$bin/}
  if ((bg)); then
    (cd "$src" && export FLEETD_URL=$url && eval "$cmd") >>"$T/background.log" 2>&1 &
    pids+=($!)
    echo "started in the background: $line"
    return
  fi
  (cd "$src" && FLEETD_URL=$url timeout 180 bash -c "$cmd") >"$T/out" 2>&1
  local got=$?
  if [[ $got == "$want" && -n "$expect" ]] && ! grep -qF -- "$expect" "$T/out"; then
    fail "$file: $line: exit $got as expected, but it did not print \"$expect\""; tail -20 "$T/out"
  elif [[ $got == "$want" ]]; then
    ok "$file: $line"
  else
    fail "$file: $line: exit $got, expected $want"; tail -20 "$T/out"
  fi
}

n=0
blocks=0
for file in "$src/README.md" "$src"/docs/*.md; do
  rel=${file#"$src"/}
  mode= inblock=0
  while IFS= read -r line || [[ -n "$line" ]]; do
    if ((inblock)); then
      if [[ "$line" == '```' ]]; then
        inblock=0
        for p in "${block_pids[@]}"; do stop_pid "$p"; wait "$p" 2>/dev/null; done
        pids=("${saved_pids[@]}")
        url=http://127.0.0.1:8080
        continue
      fi
      # the line's export of FLEETD_URL names the test's fleetd already
      [[ "$line" == export\ FLEETD_URL=* ]] && { ok "$rel: $line (the test's fleetd)"; continue; }
      before=${#pids[@]}
      run_line "$rel" "$line"
      block_pids+=("${pids[@]:$before}")
      continue
    fi
    if [[ "$line" == '<!-- docs-test: run -->' || "$line" == '<!-- docs-test: run with-fleetd -->' ]]; then
      mode=$line
      continue
    fi
    if [[ -n "$mode" && "$line" == '```sh' ]]; then
      inblock=1 blocks=$((blocks + 1))
      saved_pids=("${pids[@]}") block_pids=()
      if [[ "$mode" == *with-fleetd* ]]; then
        n=$((n + 1))
        "$bin/server/fleetd" --listen 127.0.0.1 --port 0 --insecure-no-auth --db "$T/docs-$n.db" \
          --world "$src/config/worlds/paper-6x6.json" >"$T/fleetd-$n.log" 2>&1 &
        pids+=($!)
        block_pids+=($!)
        if port=$(wait_port "$T/fleetd-$n.log"); then url=http://127.0.0.1:$port; else fail "$rel: fleetd did not start"; fi
      fi
      mode=
      continue
    fi
    [[ -n "$mode" && -n "$line" ]] && mode=  # the marker belongs to the block right after it
  done <"$file"
done
((blocks >= 3)) && ok "$blocks marked example blocks found" || fail "only $blocks marked example blocks found"
echo "$passes passed, $fails failed"
((fails == 0))

#!/bin/sh
# The clients against a fleetd with TLS and authentication on (issue 12, items 1-2), on loopback: a
# certificate made here with the openssl command; fleetctl over https (tokens, a mission, the event stream
# over wss); fleetsim's robots over wss, each with its own robot token, until the missions complete; and
# the refusals: an untrusted certificate, http:// against the TLS port, a robot without its token.
# Usage: tls_e2e.sh FLEETD FLEETSIM FLEETCTL SOURCE_DIR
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

command -v openssl >/dev/null || { say "FAIL: no openssl command (scripts/install-deps.sh installs it)"; exit 1; }
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 1 -subj /CN=localhost \
  -addext subjectAltName=IP:127.0.0.1,DNS:localhost -keyout "$T/key.pem" -out "$T/cert.pem" 2>"$T/openssl.log" ||
  { say "FAIL: openssl req"; cat "$T/openssl.log"; exit 1; }
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 1 -subj /CN=localhost \
  -addext subjectAltName=IP:127.0.0.1 -keyout "$T/other-key.pem" -out "$T/other.pem" 2>>"$T/openssl.log"

# the certificate's paths are relative to the config file's folder
mkdir -p "$T/etc"
cp "$T/cert.pem" "$T/key.pem" "$T/etc/"
cat >"$T/etc/fleetd.json" <<EOF
{"tls_cert_file": "cert.pem", "tls_key_file": "key.pem", "listen_address": "127.0.0.1", "port": 0,
 "db_path": "$T/fleetd.db", "world_file": "$SRC/config/worlds/intersection.json", "log_level": "info"}
EOF
(cd / && exec "$FLEETD" --config "$T/etc/fleetd.json") >"$T/fleetd.log" 2>&1 &
FPID=$!
PORT=
i=0
while [ $i -lt 100 ]; do
  PORT=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9][0-9]*\).*/\1/p' "$T/fleetd.log" 2>/dev/null | head -n 1)
  [ -n "$PORT" ] && break
  kill -0 "$FPID" 2>/dev/null || break
  sleep 0.1
  i=$((i + 1))
done
[ -n "$PORT" ] || { say "FAIL: fleetd did not start"; cat "$T/fleetd.log"; exit 1; }
contains "$T/fleetd.log" "TLS on" "fleetd says TLS is on"
URL=https://127.0.0.1:$PORT
ADMIN=$(cat "$T/fleetd.db.tokens.json.admin-token")
export FLEETD_TOKEN="$ADMIN"
say "fleetd on $URL"

expect 0 "fleetctl over https with --cacert" -- "$CTL" --server "$URL" --cacert "$T/cert.pem" robots
contains "$T/out" "robot1" "the robots table came over https"
expect 5 "an untrusted certificate is refused (exit 5)" -- "$CTL" --server "$URL" --cacert "$T/other.pem" robots
contains "$T/err" "tls handshake" "the refusal names the handshake"
expect 0 "--tls-insecure connects without checking" -- "$CTL" --server "$URL" --tls-insecure robots
contains "$T/err" "not checked" "--tls-insecure is said out loud"
expect 2 "http:// against the TLS port is refused" -- "$CTL" --server "http://127.0.0.1:$PORT" robots
contains "$T/err" "tls_required" "the plain answer says TLS is required"
kill -0 "$FPID" || fail "fleetd died"

export FLEETD_CACERT="$T/cert.pem"
expect 0 "a viewer token" -- "$CTL" --server "$URL" token create sim-viewer viewer
VIEWER=$(cat "$T/out")
expect 0 "robot1's token" -- "$CTL" --server "$URL" token create robot1 robot --robot robot1
R1=$(cat "$T/out")
expect 0 "robot2's token" -- "$CTL" --server "$URL" token create robot2 robot --robot robot2
R2=$(cat "$T/out")
printf '{"robot2": "%s"}\n' "$R2" >"$T/robot-tokens.json"
expect 0 "the event stream over wss" -- "$CTL" --server "$URL" events --timeout 3
contains "$T/out" "snapshot" "a snapshot over wss"

expect 0 "missions over https" -- "$CTL" --server "$URL" mission submit "$SRC/config/missions/intersection.json"
expect 0 "fleetsim's robots over wss, each with its robot token" -- \
  "$SIM" --server "$URL" --token "$VIEWER" --robot-token "robot1=$R1" --robot-tokens "$T/robot-tokens.json" \
  --speedup 50 --until-complete --timeout 60 -q
contains "$T/err" "missions completed" "every mission completed over wss"
expect 2 "a robot without its token is refused (exit 2)" -- \
  "$SIM" --server "$URL" --token "$VIEWER" --robots robot1 --timeout 20 -q
contains "$T/err" "401" "the refusal is a 401"
kill -0 "$FPID" || fail "fleetd died"

if [ "$fails" -gt 0 ]; then
  say "$fails failure(s)"
  tail -30 "$T/fleetd.log"
  exit 1
fi
say "all TLS end-to-end checks passed"

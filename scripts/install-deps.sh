#!/usr/bin/env bash
# Installs what fleetd needs from Debian 12's archive (as root), and the npm packages of the OpenAPI checks
# (tools/openapi, `npm ci` from its package-lock.json). Does nothing when everything is there.
set -euo pipefail
packages=(g++ cmake ninja-build ccache libboost1.81-dev nlohmann-json3-dev libsqlite3-dev sqlite3 libspdlog-dev
          libmimalloc-dev libcli11-dev libssl-dev openssl googletest libgtest-dev libgmock-dev curl python3
          clang-14 libclang-rt-14-dev  # clang and libFuzzer for fuzz/
          clang-format                 # scripts/format.sh --check
          clang-tidy)                  # scripts/tidy.sh
# Node.js and npm run tools/openapi (redocly, openapi-typescript, tsc, ajv): Debian's, unless the machine has them
command -v node >/dev/null || packages+=(nodejs)
command -v npm >/dev/null || packages+=(npm)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "installing: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# tools/openapi's packages, exactly as locked; again only when the lock file changed
root=$(cd "$(dirname "$0")/.." && pwd)
tools=$root/tools/openapi
if ! cmp -s "$tools/package-lock.json" "$tools/node_modules/.fleetd-lock.json"; then
  echo "npm ci in tools/openapi"
  (cd "$tools" && npm ci --no-audit --no-fund --loglevel=error)
  cp "$tools/package-lock.json" "$tools/node_modules/.fleetd-lock.json"
fi

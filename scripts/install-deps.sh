#!/usr/bin/env bash
# Installs what fleetd needs from Debian 12's archive (as root). Does nothing when everything is there.
set -euo pipefail
packages=(g++ cmake ninja-build ccache libboost1.81-dev nlohmann-json3-dev libsqlite3-dev sqlite3 libspdlog-dev
          libmimalloc-dev libcli11-dev libssl-dev openssl googletest libgtest-dev libgmock-dev curl python3
          clang-14 libclang-rt-14-dev)  # clang and libFuzzer for fuzz/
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

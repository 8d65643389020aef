#!/usr/bin/env bash
# What only the tests need beyond scripts/setup.sh (scripts/test.sh runs this): from Debian,
# chromium + chromium-driver (tests/test_hmi.py) and iproute2 (tests/test_deployment.py),
# installed with apt-get when missing and run as root (without root they are only reported
# missing: those tests then fail, never skip); from npm, node-opcua (tests/test_opcua.py).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
LOGS="$ROOT/.venv/.mlmpc-stamps"

step() { printf '[test-deps] %s\n' "$*"; }
fail() { printf '[test-deps] FAILED at step "%s": %s\n' "$1" "$2" >&2; exit 1; }
hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

mkdir -p "$LOGS"
SYSTEM_PKGS="chromium chromium-driver"
command -v ip > /dev/null || SYSTEM_PKGS="$SYSTEM_PKGS iproute2"
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ] && command -v ip > /dev/null; then
  step "system packages: chromium, chromedriver and ip present"
elif [ "$(id -u)" = 0 ]; then
  step "installing $SYSTEM_PKGS (apt-get)"
  { apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q $SYSTEM_PKGS; } \
    > "$LOGS/apt-system.log" 2>&1 || { tail -20 "$LOGS/apt-system.log" >&2; \
    fail system-packages "apt-get install $SYSTEM_PKGS failed (see $LOGS/apt-system.log)"; }
  [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ] && command -v ip > /dev/null \
    || fail system-packages "installed $SYSTEM_PKGS but chromium, chromedriver or ip is missing"
else
  step "system packages: SKIPPED, not root: $SYSTEM_PKGS missing, so tests/test_hmi.py or" \
       "tests/test_deployment.py will fail; as root: apt-get update && apt-get install -y $SYSTEM_PKGS"
fi
# --- node-opcua (tests/test_opcua.py) ----------------------------------------------------
# An OPC UA client that is not asyncua, for the interop test: npm ci from the pinned
# package-lock.json into tests/support/node_client/node_modules (no root; node and npm
# from the system).
NODE_CLIENT="$ROOT/tests/support/node_client"
node_hash=$(hash_of "$NODE_CLIENT/package-lock.json")
if [ "$(cat "$LOGS/node-client" 2>/dev/null)" = "$node_hash" ] && [ -d "$NODE_CLIENT/node_modules" ]; then
  step "node-opcua (tests): up to date"
elif command -v npm > /dev/null; then
  step "installing node-opcua for tests/test_opcua.py (npm ci)"
  (cd "$NODE_CLIENT" && npm ci --no-audit --no-fund > "$LOGS/npm-node-client.log" 2>&1) \
    || { tail -20 "$LOGS/npm-node-client.log" >&2; \
    fail node-client "npm ci in $NODE_CLIENT failed (see $LOGS/npm-node-client.log)"; }
  echo "$node_hash" > "$LOGS/node-client"
else
  step "node-opcua (tests): SKIPPED, no npm: tests/test_opcua.py's interop test will fail"
fi

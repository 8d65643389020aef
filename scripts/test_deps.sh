#!/usr/bin/env bash
# What only the tests need beyond scripts/setup.sh, from Debian (scripts/test.sh runs this):
# chromium + chromium-driver (tests/test_hmi.py) and iproute2 (tests/test_deployment.py),
# installed with apt-get when missing and run as root; without root they are only
# reported missing (those tests then fail, never skip).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
LOGS="$ROOT/.venv/.mlmpc-stamps"

step() { printf '[test-deps] %s\n' "$*"; }
fail() { printf '[test-deps] FAILED at step "%s": %s\n' "$1" "$2" >&2; exit 1; }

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

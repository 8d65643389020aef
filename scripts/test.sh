#!/usr/bin/env bash
# README command 2: set up if needed (and the tests' system packages), then run the whole
# test suite (args go to pytest).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
bash "$ROOT/scripts/test_deps.sh"
# shellcheck source=env.sh
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec python -m pytest "$@"

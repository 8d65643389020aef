#!/usr/bin/env bash
# README command 1: set up if needed, then run the main job (args go to run_campaign.py).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
# shellcheck source=env.sh
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec python scripts/smoke_graph.py "$@"

#!/usr/bin/env bash
# README command 1: set up if needed (no root, no system package), then run the main job:
# the default reactor campaign (Method 1, 10 batches) through the ROS 2 node graph into
# runs/default with the installed command mlmpc-campaign (args go to it, e.g.
# --set learner.method=m2; MLMPC_OUT picks the folder).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
# shellcheck source=env.sh
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec mlmpc-campaign --config config/reactor_default.yaml --out "${MLMPC_OUT:-runs/default}" "$@"

#!/usr/bin/env bash
# The main job (README command): a short demo run of the whole system on a shipped map:
# map node, world, coordinator, 4 MPC trackers, recorder -> MCAP bag, score, figures, animation.
# Extra args are passed to the launcher (e.g. --duration 30 --map spiral).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec python scripts/run_mission.py --map jagged --method dynamic-ellipsoid --trackers 4 --targets 15 \
  --duration 60 --seed 1 --out out/demo --overwrite "$@"

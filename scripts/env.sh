#!/usr/bin/env bash
# Sourced by scripts/demo.sh and scripts/test.sh: creates .venv on first use,
# installs the pinned packages and the ROS packages (editable), and is a
# no-op when nothing changed (a stamp holds the hash of everything it installs).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
stamp_hash() {
  cat "$ROOT/requirements.lock" "$ROOT"/ros2_ws/src/*/setup.py "$ROOT"/ros2_ws/src/*/package.xml \
    "$ROOT/ros2_ws/src/tracker_mpc/tracker_mpc/blasfeo.py" | sha256sum | cut -d' ' -f1
}
want="$(stamp_hash)"
exec 9>"$ROOT/.venv.lock"
flock 9  # one set-up at a time (parallel shells, CI)
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$VENV/.stamp" 2>/dev/null)" != "$want" ]; then
  echo "[env] setting up $VENV (first run or changed requirements)..." >&2
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$ROOT/requirements.lock" 2> >(grep -v "is ignored: it is neither" >&2)
  for pkg in ellipsoid_map monitoring_common map_publisher tracker_mpc target_sim coordinator monitoring_bringup; do
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e "$ROOT/ros2_ws/src/$pkg" 2> >(grep -v "is ignored: it is neither" >&2)
  done
  # BLASFEO for this CPU (FATROP's linear algebra; tracker_mpc/blasfeo.py): the casadi wheel's stays if this fails
  "$VENV/bin/python" -m tracker_mpc.blasfeo install "$VENV/src" >&2 \
    || echo "[env] warning: the optimised BLASFEO was not built; the MPC uses the casadi wheel's (slower)" >&2
  echo "$want" > "$VENV/.stamp"
  echo "[env] ready" >&2
fi
flock -u 9
export PATH="$VENV/bin:$PATH"
export PYTHONUNBUFFERED=1
export MPLBACKEND=Agg
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

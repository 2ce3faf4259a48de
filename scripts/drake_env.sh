#!/usr/bin/env bash
# Optional: the Drake baseline of scripts/bench_drake.py lives in its own venv, .venv-drake (gitignored),
# so the project itself never depends on Drake.  Usage: bash scripts/drake_env.sh  (idempotent).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv-drake"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
DRAKE_VERSION=1.51.1  # pinned: the benchmark's numbers are for this Drake
want="drake==$DRAKE_VERSION"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$VENV/.stamp" 2>/dev/null)" != "$want" ]; then
  echo "[drake-env] setting up $VENV ($want, ~250 MB)..." >&2
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check "$want" 2> >(grep -v "is ignored: it is neither" >&2)
  "$VENV/bin/python" -c "import pydrake.geometry.optimization" # fails loudly if the wheel does not load
  echo "$want" > "$VENV/.stamp"
  echo "[drake-env] ready: $VENV/bin/python" >&2
fi

#!/usr/bin/env bash
# The README's test command and what CI runs: ruff, mypy, then pytest (per-test timeout).
# Extra args go to pytest, e.g. `bash scripts/test.sh tests/test_x.py -x -q` or `-m slow`.
# All three always run; the exit code is non-zero if any of them failed.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/env.sh" || exit 1
set +e
cd "$ROOT"
failed=()
echo "[test] ruff check" >&2
ruff check --quiet . || failed+=(ruff)
echo "[test] mypy" >&2
mypy || failed+=(mypy)
echo "[test] pytest" >&2
python -m pytest "$@"
rc=$?
[ "$rc" -eq 0 ] || failed+=("pytest (exit $rc)")
if [ "${#failed[@]}" -gt 0 ]; then
  echo "[test] FAILED: ${failed[*]}" >&2
  exit 1
fi

#!/usr/bin/env bash
# Read a recorded bag with the libraries Foxglove Studio uses to open MCAP files: @mcap/core's
# indexed reader (CRCs checked, zstd/lz4 via @mcap/support), each channel's ros2msg schema parsed
# by @foxglove/rosmsg and every message decoded by @foxglove/rosmsg2-serialization.
#   bash scripts/check_bag_foxglove.sh OUT/bag      (a bag directory or one .mcap file)
# Prints one JSON line (messages per topic); a bad bag gives one "error: ..." line and exit 2.
# Needs node and npm (Debian: apt install nodejs npm); the pinned packages of tools/foxglove_check
# (package-lock.json) are installed there on first use.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
tool="$root/tools/foxglove_check"
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "error: node and npm are needed for this check (Debian: apt install nodejs npm)" >&2
  exit 2
fi
(
  flock 9  # tests may start two checks at once
  if [ ! -f "$tool/node_modules/.package-lock.json" ] || [ "$tool/package-lock.json" -nt "$tool/node_modules/.package-lock.json" ]; then
    npm ci --prefix "$tool" --no-audit --no-fund --loglevel=error >&2
  fi
) 9>"$tool/.install.lock"
exec node "$tool/check_bag.mjs" "$@"

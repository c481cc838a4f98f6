# shellcheck shell=bash
# Sourced by scripts/test (after env.sh): makes sure Foxglove's own MCAP and
# ROS 2 message readers exist in tests/foxglove/node_modules for
# nodes/recorder/tests/visualization.rs, installed with `npm ci` from
# tests/foxglove/package-lock.json (every package pinned), and again only when
# that lock file changes (a stamp file, as env.sh does). Needs Node.js and npm
# (the registry once); exports BOXPUSH_NODE, the node the tests run.
#
# Needs BOXPUSH_ROOT (env.sh sets it).
set -euo pipefail

FOXGLOVE_DIR="$BOXPUSH_ROOT/tests/foxglove"
FOXGLOVE_LOCK="$FOXGLOVE_DIR/package-lock.json"
FOXGLOVE_STAMP="$FOXGLOVE_DIR/node_modules/.boxpush-package-lock.sha256"

if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "boxpush: Foxglove's readers need Node.js and npm (node $(command -v node || echo missing)," \
    "npm $(command -v npm || echo missing))" >&2
  return 1 2>/dev/null || exit 1
fi

foxglove_want="$(sha256sum "$FOXGLOVE_LOCK" | cut -d' ' -f1)"
foxglove_have="$(cat "$FOXGLOVE_STAMP" 2>/dev/null || true)"
if [ "$foxglove_want" != "$foxglove_have" ]; then
  echo "boxpush: installing Foxglove's readers (tests/foxglove/package-lock.json, ~1 MB) with npm ci" >&2
  # npm ci removes node_modules first, so the stamp goes with it.
  (cd "$FOXGLOVE_DIR" && npm ci --no-audit --no-fund --loglevel=error >&2)
  echo "$foxglove_want" >"$FOXGLOVE_STAMP"
fi
export BOXPUSH_NODE="${BOXPUSH_NODE:-$(command -v node)}"

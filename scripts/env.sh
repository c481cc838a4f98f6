# shellcheck shell=bash
# Sourced by scripts/boxpush and scripts/test: makes sure the project venv
# (libtorch for tch, plus the Python interop tools) exists, then exports what
# cargo needs to build and link against it. Installs only what is missing:
# a second run downloads nothing.
set -euo pipefail

BOXPUSH_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$BOXPUSH_ROOT/.venv"
REQS="$BOXPUSH_ROOT/requirements.txt"
STAMP="$VENV/.boxpush-requirements.sha256"

want_hash="$(sha256sum "$REQS" | cut -d' ' -f1)"
have_hash="$(cat "$STAMP" 2>/dev/null || true)"

if [ ! -x "$VENV/bin/python" ]; then
  echo "boxpush: creating the Python venv in .venv (once)" >&2
  python3 -m venv "$VENV"
fi
if [ "$want_hash" != "$have_hash" ]; then
  echo "boxpush: installing requirements.txt into .venv (torch is ~4.7 GB, ~2 min, once)" >&2
  "$VENV/bin/python" -m pip install --disable-pip-version-check -q -r "$REQS"
  echo "$want_hash" >"$STAMP"
fi

# .cargo/config.toml points LIBTORCH at .venv/torch; build.rs turns the
# location torch-sys reports into an rpath, so binaries need no LD_LIBRARY_PATH.
if [ ! -e "$VENV/torch/lib/libtorch_cpu.so" ]; then
  purelib="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  ln -sfn "$purelib/torch" "$VENV/torch"
fi

# Also exported here, because cargo only reads .cargo/config.toml when it is
# run from inside the checkout.
export LIBTORCH="${LIBTORCH:-$VENV/torch}"
export LIBTORCH_CXX11_ABI="${LIBTORCH_CXX11_ABI:-1}"

# The interop tests run this python (cyclonedds, rosbags, mcap-ros2-support).
export BOXPUSH_PYTHON="$VENV/bin/python"

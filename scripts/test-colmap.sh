#!/usr/bin/env bash
# COLMAP bridge against the real tools (issue 6): installs Debian's colmap
# 3.8 and pycolmap 4.2.1 (venv under target/) when missing, then runs the
# ignored cross-check tests in cli/tests/colmap_real.rs:
#   - a binary model plantscan writes is read by `colmap model_analyzer`,
#     whose printed counts equal `plantscan colmap analyze`;
#   - `colmap model_converter --output_type TXT` equals `plantscan colmap
#     convert --output-type txt` value for value (and COLMAP's BIN from
#     plantscan's text is the same model);
#   - pycolmap writes 4.x models (rigs, frames; its own synthetic rigs of
#     two cameras, and plantscan's model rewritten) that plantscan reads,
#     with pycolmap's statistics.
# Safe to re-run; called from scripts/test-all.sh. ~1 min after the first
# install on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
say() { printf '\n==> %s\n' "$*"; }

if ! command -v colmap >/dev/null 2>&1; then
  say "installing Debian's colmap (3.8)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq colmap
fi
{ colmap -h 2>&1 || true; } | head -1

VENV=target/pycolmap-venv
PY="$VENV/bin/python"
if ! "$PY" -c 'import pycolmap, sys; sys.exit(pycolmap.__version__ != "4.2.1")' 2>/dev/null; then
  say "installing pycolmap 4.2.1 into $VENV"
  python3 -m venv "$VENV"
  "$PY" -m pip install -q --disable-pip-version-check 'pycolmap==4.2.1'
fi
"$PY" -c 'import pycolmap; print("pycolmap", pycolmap.__version__)'

say "COLMAP 3.8 / pycolmap 4.2.1 cross-checks"
COLMAP="$(command -v colmap)" PYCOLMAP_PYTHON="$PWD/$PY" \
  cargo test -p plantscan --test colmap_real --locked -- --ignored

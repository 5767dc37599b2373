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
#     with pycolmap's statistics;
#   - dense without CUDA: a rendered capture (16 views, 640x480) written as
#     an image_undistorter workspace with the true depth/normal maps,
#     `colmap stereo_fusion`, then `plantscan colmap --known-distance`
#     between two camera centres: leaf count and stem height (<= 3 %);
#   - sparse SfM: a rendered capture through colmap's feature_extractor,
#     exhaustive_matcher and mapper, and through pycolmap 4.2.1: counts
#     equal model_analyzer's / pycolmap's, camera centres match the
#     rendered ones after a similarity (Umeyama).
# Safe to re-run; called from scripts/test-all.sh. About 4 min wall on the
# shared 2-core machine at load 10 (~2 CPU-min) after the first install.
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

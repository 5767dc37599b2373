#!/usr/bin/env bash
# Python bindings: builds the abi3 wheel (python/build.sh), installs it into
# a fresh venv under target/py/ with the test dependencies, checks
# `import plantscan` and runs the pytest suite (incl. a Dask LocalCluster)
# against the release CLI (Python results must equal the CLI's).
# Safe to re-run; installs only what is missing. Called by test-all.sh.
# pycolmap 4.2.1 is installed for the pycolmap interop test; set
# PLANTSCAN_PY_EXTRAS="open3d-cpu pymeshlab" to also test the Open3D and
# pymeshlab helpers (off by default: large downloads; see docs/python.md).
set -euo pipefail
cd "$(dirname "$0")/.."
say() { printf '\n==> %s\n' "$*"; }

py=${PYTHON:-python3}
if ! command -v "$py" >/dev/null 2>&1; then
  echo "error: python3 not found; the Python bindings need CPython >= 3.9" >&2
  exit 1
fi
if ! "$py" -c 'import venv, ensurepip' >/dev/null 2>&1; then
  say "installing python3-venv"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq python3-venv
fi

say "python: building the wheel"
cargo build --release --locked -q -p plantscan
wheel=$(python/build.sh | tail -1)

say "python: fresh venv with $(basename "$wheel")"
venv=target/py/test-venv
rm -rf "$venv"
"$py" -m venv "$venv"
pip=("$venv/bin/pip" install -q --disable-pip-version-check)
"${pip[@]}" "$wheel" pytest numpy pandas dask distributed 'pycolmap==4.2.1' ${PLANTSCAN_PY_EXTRAS:-}
# Import from outside the source tree, so the installed wheel is what loads.
(cd "$venv" && bin/python -c 'import plantscan, plantscan.dask, plantscan.interop; print("import plantscan", plantscan.__version__, "ok")')

say "python: pytest"
PLANTSCAN_BIN="${CARGO_TARGET_DIR:-$PWD/target}/release/plantscan" "$venv/bin/pytest" -q -p no:cacheprovider python/tests

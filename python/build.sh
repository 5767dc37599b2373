#!/usr/bin/env bash
# Builds the plantscan abi3 wheel (CPython >= 3.9, one wheel for all) into
# target/wheels/. Installs maturin into target/py/build-venv if it is not
# there. Usage: python/build.sh [--debug]   (prints the wheel's path last)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
py=${PYTHON:-python3}
venv="$root/target/py/build-venv"
if [ ! -x "$venv/bin/maturin" ]; then
  echo "==> installing maturin into $venv" >&2
  "$py" -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check "maturin>=1.7,<2"
fi
profile=(--release)
[ "${1:-}" = "--debug" ] && profile=()
rm -f "$root"/target/wheels/plantscan-*.whl
"$venv/bin/maturin" build "${profile[@]}" --locked \
  --manifest-path "$root/python/Cargo.toml" \
  --interpreter "$(command -v "$py")" \
  --out "$root/target/wheels" >&2
ls -1 "$root"/target/wheels/plantscan-*.whl | tail -1

#!/usr/bin/env bash
# Side-by-side screened Poisson: plantscan vs Open3D
# (create_from_point_cloud_poisson) vs pymeshlab
# (generate_surface_reconstruction_screened_poisson), same depth, same
# oriented clouds (a 100k-point leaf set and a 1M-point plant, normals by
# plantscan), one run each. Not part of the test command. Idempotent: the
# venv (target/bench-venv) and the clouds are reused.
#
# Environment: DEPTH (8).
set -euo pipefail
cd "$(dirname "$0")/.."
DEPTH="${DEPTH:-8}"
VENV=target/bench-venv
WORK=target/bench-peer/poisson
say() { printf '==> %s\n' "$*" >&2; }

if ! dpkg -s libusb-1.0-0 >/dev/null 2>&1; then
  say "installing libusb-1.0-0 (needed by Open3D)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq libusb-1.0-0
fi
[ -x "$VENV/bin/python" ] || { say "creating $VENV"; python3 -m venv "$VENV"; }
if ! "$VENV/bin/python" -c 'import open3d, pymeshlab, numpy' >/dev/null 2>&1; then
  say "installing open3d-cpu, pymeshlab, numpy into $VENV"
  "$VENV/bin/python" -m pip install -q open3d-cpu pymeshlab numpy
fi
say "building (release)"
cargo build --release -q -p plantscan-core --example poisson_peer
mkdir -p "$WORK"
if [ ! -s "$WORK/plant.ply" ]; then
  say "generating oriented clouds"
  target/release/examples/poisson_peer gen "$WORK"
fi
for c in leaves.ply plant.ply; do
  say "plantscan on $c"
  target/release/examples/poisson_peer run "$WORK/$c" "$DEPTH" > "$WORK/plantscan-$c.json"
done
say "Open3D and pymeshlab"
"$VENV/bin/python" bench/peer_poisson.py "$WORK" "$DEPTH" | tee "$WORK/peer.txt"
uptime

#!/usr/bin/env bash
# Side-by-side DBSCAN / Euclidean clustering: plantscan vs Open3D vs
# scikit-learn, same cloud, same eps / min_points, one run. See
# bench/README.md. Idempotent: the Python venv (target/bench-venv) and the
# cloud are reused when present.
#
# Environment (all optional): POINTS (1000000), SPECIES (tomato), STAGE (0.8),
# SEED (7), MIN_PTS (10), EPS (plantscan's automatic eps), REPEAT (3).
set -euo pipefail
cd "$(dirname "$0")/.."

POINTS="${POINTS:-1000000}"
SPECIES="${SPECIES:-tomato}"
STAGE="${STAGE:-0.8}"
SEED="${SEED:-7}"
MIN_PTS="${MIN_PTS:-10}"
REPEAT="${REPEAT:-3}"
VENV=target/bench-venv
WORK="target/bench-peer/${SPECIES}-${STAGE}-${SEED}-${POINTS}"

say() { printf '==> %s\n' "$*" >&2; }

# --- system library Open3D needs ---------------------------------------------
if ! dpkg -s libusb-1.0-0 >/dev/null 2>&1; then
  say "installing libusb-1.0-0 (needed by Open3D)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0
fi

# --- Python venv with the peers -------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV"
  python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import open3d, sklearn, numpy' >/dev/null 2>&1; then
  say "installing open3d-cpu, scikit-learn, numpy into $VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q open3d-cpu scikit-learn numpy
fi

# --- plantscan: build, generate the cloud, time it ------------------------------
say "building plantscan (release)"
cargo build --release -q -p plantscan
cargo build --release -q -p plantscan-core --example seg_peer
mkdir -p "$WORK"
if [ ! -s "$WORK/plant/plant.ply" ]; then
  say "generating a ${POINTS}-point ${SPECIES} (stage ${STAGE}, seed ${SEED}, no ground)"
  target/release/plantscan synth --species "$SPECIES" --stage "$STAGE" --points "$POINTS" \
    --no-ground --seed "$SEED" --out "$WORK/plant" >/dev/null
fi
CLOUD="$WORK/plant/plant.ply"
eps_arg=()
[ -n "${EPS:-}" ] && eps_arg=(--eps "$EPS")
say "plantscan timings"
target/release/examples/seg_peer "$CLOUD" "$WORK" --min-pts "$MIN_PTS" --repeat "$REPEAT" \
  "${eps_arg[@]}" > "$WORK/plantscan.json"
say "Open3D and scikit-learn timings (same eps and min_points)"
"$VENV/bin/python" bench/peer_dbscan.py "$CLOUD" "$WORK/plantscan.json" "$WORK" --repeat "$REPEAT" \
  | tee "$WORK/peer.txt"

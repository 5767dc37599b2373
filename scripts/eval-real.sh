#!/usr/bin/env bash
# Evaluates segment::auto on the labelled real scans in ../shared/data/real
# (TrackPlant3D ground truth: maize, tomato, sorghum, tobacco). The data are
# research-use only and never copied into the repository; when they are
# absent the script says so and exits 0.
#
# usage: scripts/eval-real.sh [--max N]   (N files per species, evenly spread)
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
data="${PLANTSCAN_REAL_DATA:-$here/../shared/data/real}/trackplant3d_dev/gt"
if [ ! -d "$data" ]; then
    echo "eval-real: $data not found; skipping"
    exit 0
fi
cd "$here"
cargo run --quiet --release -p plantscan-core --example seg_eval_real -- "$data" "$@"

#!/usr/bin/env bash
# A real COLMAP on a rendered synthetic capture (issue 6): renders a small
# capture with `plantscan synth --render`, runs COLMAP's sparse pipeline on
# the CPU (feature_extractor, matcher, mapper) and checks with
# `colmap model_analyzer` that at least 90 % of the images register.
# Installs Debian's colmap if it is missing. Safe to re-run; everything it
# writes is under target/render-colmap/.
#
# Environment (all optional):
#   RENDER_COLMAP_IMAGES   images to render (default 24)
#   RENDER_COLMAP_RINGS    camera rings (default 2)
#   RENDER_COLMAP_SIZE     WxH (default 640x480)
#   RENDER_COLMAP_MATCHER  exhaustive | sequential (default exhaustive)
#   RENDER_COLMAP_ARGS     extra arguments for `plantscan synth`
#                          (default: --species tomato --pot --seed 1)
#   RENDER_COLMAP_MIN      minimum fraction of registered images (default 0.9)
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\n==> %s\n' "$*"; }
N=${RENDER_COLMAP_IMAGES:-24}
RINGS=${RENDER_COLMAP_RINGS:-2}
SIZE=${RENDER_COLMAP_SIZE:-640x480}
W=${SIZE%x*}
H=${SIZE#*x}
MATCHER=${RENDER_COLMAP_MATCHER:-exhaustive}
SYNTH_ARGS=${RENDER_COLMAP_ARGS:---species tomato --pot --seed 1}
MIN=${RENDER_COLMAP_MIN:-0.9}
OUT=target/render-colmap

# --- colmap (Debian 12: colmap 3.8, CPU only) --------------------------------
if ! command -v colmap >/dev/null 2>&1; then
  say "installing Debian package: colmap"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq \
    --no-install-recommends colmap
fi
# Headless: never let Qt look for a display.
export QT_QPA_PLATFORM=offscreen

say "render: $N images ${W}x${H}, $RINGS rings ($SYNTH_ARGS)"
cargo build --release --locked -q -p plantscan
rm -rf "$OUT"
mkdir -p "$OUT"
t0=$(date +%s.%N)
# shellcheck disable=SC2086
target/release/plantscan --quiet synth $SYNTH_ARGS --render "$N" --rings "$RINGS" \
  --width "$W" --height "$H" --out "$OUT"
t1=$(date +%s.%N)

say "colmap feature_extractor"
colmap feature_extractor --database_path "$OUT/database.db" --image_path "$OUT/images" \
  --ImageReader.camera_model PINHOLE --ImageReader.single_camera 1 \
  --SiftExtraction.use_gpu 0 >"$OUT/extract.log" 2>&1 || { tail -20 "$OUT/extract.log"; exit 1; }
t2=$(date +%s.%N)
say "colmap ${MATCHER}_matcher"
colmap "${MATCHER}_matcher" --database_path "$OUT/database.db" \
  --SiftMatching.use_gpu 0 >"$OUT/match.log" 2>&1 || { tail -20 "$OUT/match.log"; exit 1; }
t3=$(date +%s.%N)
say "colmap mapper"
mkdir -p "$OUT/sparse"
colmap mapper --database_path "$OUT/database.db" --image_path "$OUT/images" \
  --output_path "$OUT/sparse" >"$OUT/map.log" 2>&1 || { tail -20 "$OUT/map.log"; exit 1; }
t4=$(date +%s.%N)

# The largest model (the mapper may split the capture into several).
best=""; best_reg=0; best_pts=0
for m in "$OUT"/sparse/*/; do
  [ -f "$m/images.bin" ] || continue
  colmap model_analyzer --path "$m" >"$m/analyzer.log" 2>&1 || continue
  reg=$(sed -n 's/.*Registered images: *\([0-9]*\).*/\1/p' "$m/analyzer.log" | head -1)
  pts=$(sed -n 's/.*Points: *\([0-9]*\).*/\1/p' "$m/analyzer.log" | head -1)
  if [ "${reg:-0}" -gt "$best_reg" ]; then best="$m"; best_reg=$reg; best_pts=${pts:-0}; fi
done
[ -n "$best" ] && cat "$best/analyzer.log" | grep -E "Cameras|Images|Registered|Points|Observations|Mean" || true

secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
echo "render $(secs "$t0" "$t1") s, extract $(secs "$t1" "$t2") s, match $(secs "$t2" "$t3") s, map $(secs "$t3" "$t4") s (load: $(cut -d' ' -f1-3 /proc/loadavg))"
echo "registered $best_reg / $N images, $best_pts points (model ${best:-none})"
if awk -v r="$best_reg" -v n="$N" -v m="$MIN" 'BEGIN { exit !(r >= m * n) }'; then
  echo "render-colmap: ok"
else
  echo "render-colmap: FAILED: fewer than ${MIN} of the images registered" >&2
  exit 1
fi

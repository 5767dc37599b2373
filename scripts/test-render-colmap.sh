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
#   RENDER_COLMAP_SIFT     extra feature_extractor options, e.g.
#                          "--SiftExtraction.max_num_features 4096"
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
TIMEFORMAT='%R s (cpu %U s user + %S s sys)'
: >"$OUT/times.log"
# step NAME LOG COMMAND...: runs COMMAND with its output in LOG, appends
# "NAME: wall (cpu)" to times.log, shows the log's tail on failure.
step() {
  local name=$1 log=$2; shift 2
  say "$name"
  local t
  if ! t=$( { time "$@" >"$log" 2>&1; } 2>&1 ); then
    tail -20 "$log"; echo "$name failed" >&2; exit 1
  fi
  echo "$name: $t" >>"$OUT/times.log"
}
# shellcheck disable=SC2086
step render "$OUT/render.log" target/release/plantscan --quiet synth $SYNTH_ARGS \
  --render "$N" --rings "$RINGS" --width "$W" --height "$H" --out "$OUT"
step feature_extractor "$OUT/extract.log" colmap feature_extractor \
  --database_path "$OUT/database.db" --image_path "$OUT/images" \
  --ImageReader.camera_model PINHOLE --ImageReader.single_camera 1 \
  --SiftExtraction.use_gpu 0 ${RENDER_COLMAP_SIFT:-} # (word splitting intended)
step "${MATCHER}_matcher" "$OUT/match.log" colmap "${MATCHER}_matcher" \
  --database_path "$OUT/database.db" --SiftMatching.use_gpu 0
mkdir -p "$OUT/sparse"
step mapper "$OUT/map.log" colmap mapper --database_path "$OUT/database.db" \
  --image_path "$OUT/images" --output_path "$OUT/sparse"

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

if [ -n "$best" ] && command -v python3 >/dev/null 2>&1; then
  mkdir -p "$OUT/txt"
  colmap model_converter --input_path "$best" --output_path "$OUT/txt" --output_type TXT >/dev/null 2>&1 \
    && python3 scripts/render_colmap_eval.py "$OUT" || true
fi
cat "$OUT/times.log"
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "registered $best_reg / $N images, $best_pts points (model ${best:-none})"
if awk -v r="$best_reg" -v n="$N" -v m="$MIN" 'BEGIN { exit !(r >= m * n) }'; then
  echo "render-colmap: ok"
else
  echo "render-colmap: FAILED: fewer than ${MIN} of the images registered" >&2
  exit 1
fi

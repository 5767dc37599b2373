#!/usr/bin/env bash
# End-to-end benchmark of `plantscan measure` (read + clean + segment +
# traits + write, without leaf areas: `--no-area`) on 400,000-point synthetic
# plants, plant points only and
# with ground, as the traits issue asks (target: under 10 s on 2 cores).
# Prints one line per cloud: wall time (best of 3), one run with the per-leaf
# Poisson areas (measure's default), leaves found vs truth.
#
# usage: bash bench/measure_400k.sh
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"
cargo build --release --quiet -p plantscan
bin="$here/target/release/plantscan"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
for sp in tomato maize chilli; do
    for ground in no-ground ground; do
        flag=()
        [ "$ground" = no-ground ] && flag=(--no-ground)
        "$bin" synth --species "$sp" --stage 0.8 --points 400000 "${flag[@]}" \
            --out "$work/$sp-$ground" --quiet
        best=""
        for _ in 1 2 3; do
            t0=$EPOCHREALTIME
            "$bin" measure "$work/$sp-$ground/plant.ply" --out "$work/$sp-$ground/out" \
                --no-area --quiet
            t1=$EPOCHREALTIME
            best=$(awk -v a="$t0" -v b="$t1" -v m="$best" \
                'BEGIN { t = b - a; if (m == "" || t < m) print t; else print m }')
        done
        # Once more with the per-leaf Poisson areas (the default of measure).
        t0=$EPOCHREALTIME
        "$bin" measure "$work/$sp-$ground/plant.ply" --out "$work/$sp-$ground/area" --quiet
        t1=$EPOCHREALTIME
        with_area=$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')
        python3 - "$work/$sp-$ground" "$best" "$sp" "$ground" "$with_area" <<'PY'
import json, sys
d, best, sp, ground, with_area = sys.argv[1:6]
t = json.load(open(f"{d}/out/traits.json"))
tr = json.load(open(f"{d}/truth.json"))
s = json.load(open(f"{d}/out/segmentation.json"))
print(f"{sp:<8} {ground:<9} input {s['points']['input']:>7} plant {s['points']['after_cleaning']:>7} "
      f"measure {float(best):6.2f} s  with area {float(with_area):6.2f} s   leaves {t['plant']['leaf_count']:>3} (truth {tr['leaf_count']})")
PY
    done
done

#!/usr/bin/env bash
# Scaling of `plantscan batch` from 1 to 2 threads: 50 synthetic plants of
# 100,000 points (species and seeds mixed, ground included), measured with
# `--jobs 1` and then `--jobs 2` into fresh output folders (no resume).
# Prints both wall times and the ratio (target >= 1.8x on 2 cores), with
# the load average before and after: other processes on the machine lower
# the ratio, so quote it beside the load.
#
# usage: bash bench/batch_scaling.sh [PLANTS] [POINTS]
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"
n=${1:-50}
pts=${2:-100000}
command -v /usr/bin/time >/dev/null || { echo "needs /usr/bin/time (apt-get install time)" >&2; exit 1; }
cargo build --release --quiet -p plantscan
bin="$here/target/release/plantscan"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
species=(tomato maize chilli lettuce cauliflower)
mkdir -p "$work/in"
for i in $(seq 1 "$n"); do
    sp=${species[$(( (i - 1) % ${#species[@]} ))]}
    "$bin" synth --species "$sp" --stage 0.8 --points "$pts" --seed "$i" \
        --out "$work/s$i" --quiet
    mv "$work/s$i/plant.ply" "$work/in/$(printf 'p%02d' "$i")_$sp.ply"
    rm -rf "$work/s$i"
done
echo "inputs: $n plants x $pts points; load before: $(cut -d' ' -f1-3 /proc/loadavg)"
# Wall and CPU (user + sys) seconds of one batch run: "WALL CPU".
run() {
    local jobs=$1
    /usr/bin/time -f "%e %U %S" -o "$work/time$jobs" \
        "$bin" --quiet batch "$work/in" --out "$work/out$jobs" --jobs "$jobs" || true
    awk '{ printf "%.2f %.2f", $1, $2 + $3 }' "$work/time$jobs"
}
read -r t1 c1 <<<"$(run 1)"
echo "jobs 1: $t1 s wall, $c1 s CPU   (load $(cut -d' ' -f1-3 /proc/loadavg))"
read -r t2 c2 <<<"$(run 2)"
echo "jobs 2: $t2 s wall, $c2 s CPU   (load $(cut -d' ' -f1-3 /proc/loadavg))"
# CPU per wall second: what the run got from the machine (2.0 = both cores).
awk -v a="$c1" -v b="$t1" -v c="$c2" -v d="$t2" 'BEGIN {
    printf "cores used: jobs 1 %.2f, jobs 2 %.2f; CPU work jobs2/jobs1 %.2f (1.0 = no parallel overhead)\n",
        a / b, c / d, c / a }'
ok1=$(grep -c ',ok,' "$work/out1/summary.csv" || true)
ok2=$(grep -c ',ok,' "$work/out2/summary.csv" || true)
echo "measured: $ok1 / $ok2 of $n"
awk -v a="$t1" -v b="$t2" 'BEGIN { printf "RATIO batch jobs1/jobs2 = %.2fx (target >= 1.8x)\n", a / b }'

#!/usr/bin/env bash
# Debian 12's meshlabserver 2020.09 runs plantscan's filters from an .mlx
# script, headless (xvfb-run). meshlabserver loads plugins from
# <dir of its real executable>/../lib/<triplet>/meshlab/plugins (Debian's
# layout), so the test copies a prefix under target/meshlab/prefix-2020
# (bin/meshlabserver, lib/<triplet>/meshlab/{libmeshlab-common.so, plugins/ =
# Debian's plugins + ours}) instead of writing under /usr. Checks: the filters are listed, segmentation writes vertex
# quality = leaf id and colours equal to `plantscan segment` on the same
# synthetic plant, traits are logged, and a bad (all-NaN) cloud makes the
# script fail with plantscan's message instead of crashing.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
plugin="${PLANTSCAN_MESHLAB_PLUGIN:-$root/target/meshlab/meshlab2020/libfilter_plantscan.so}"
bin="${PLANTSCAN_BIN:-$root/target/debug/plantscan}"
py="${PLANTSCAN_PYTHON:-$root/target/meshlab-venv/bin/python}"
[ -x "$py" ] || py=python3
triplet="$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)"
sys_lib="/usr/lib/$triplet/meshlab"

prefix="$root/target/meshlab/prefix-2020"
rm -rf "$prefix"
plugdir="$prefix/lib/$triplet/meshlab/plugins"
mkdir -p "$prefix/bin" "$plugdir"
cp /usr/bin/meshlabserver "$prefix/bin/"
ln -s "$sys_lib/libmeshlab-common.so" "$prefix/lib/$triplet/meshlab/"
for p in "$sys_lib"/plugins/*.so; do ln -s "$p" "$plugdir/"; done
cp "$plugin" "$plugdir/libfilter_plantscan.so"
server() { xvfb-run -a -s "-screen 0 640x480x24" "$prefix/bin/meshlabserver" "$@"; }

work="$(mktemp -d)"
trap '[ -n "${KEEP:-}" ] || rm -rf "$work"' EXIT
pass=0 fail=0
check() { # name, command...
	local name="$1"
	shift
	if "$@"; then
		pass=$((pass + 1))
		echo "ok   $name"
	else
		fail=$((fail + 1))
		echo "FAIL $name"
	fi
}

# 1. the filters are registered
server -d "$work/filters.txt" >"$work/dump.log" 2>&1 || true
check "filters listed" grep -q "Plant: segment stem and leaves" "$work/filters.txt"
check "all four filters" bash -c "[ \$(grep -c '^\\*Plant: \\|Plant: ' '$work/filters.txt') -ge 4 ]"
check "leaf meshes filter listed" grep -q "Plant: leaf meshes (screened Poisson)" "$work/filters.txt"

# 2. segmentation of a synthetic plant, compared with the CLI
"$bin" --quiet synth --species tomato --stage 0.5 --points 8000 --seed 4 --out "$work/plant" --no-ground
"$bin" --quiet segment "$work/plant/plant.ply" --out "$work/seg"
cat >"$work/segment.mlx" <<'MLX'
<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Plant: segment stem and leaves">
  <Param type="RichEnum" value="0" name="method" enum_cardinality="4" enum_val0="auto" enum_val1="euclidean" enum_val2="dbscan" enum_val3="kmeans" description="Method" tooltip=""/>
  <Param type="RichFloat" value="0" name="radius" description="Radius" tooltip=""/>
  <Param type="RichInt" value="0" name="min_points" description="Min points" tooltip=""/>
  <Param type="RichBool" value="true" name="clean" description="Clean first" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_x" description="Up X" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_y" description="Up Y" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_z" description="Up Z" tooltip=""/>
 </filter>
 <filter name="Plant: measure traits">
  <Param type="RichEnum" value="0" name="method" enum_cardinality="4" enum_val0="auto" enum_val1="euclidean" enum_val2="dbscan" enum_val3="kmeans" description="Method" tooltip=""/>
  <Param type="RichFloat" value="0" name="radius" description="Radius" tooltip=""/>
  <Param type="RichInt" value="0" name="min_points" description="Min points" tooltip=""/>
  <Param type="RichBool" value="true" name="clean" description="Clean first" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_x" description="Up X" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_y" description="Up Y" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_z" description="Up Z" tooltip=""/>
  <Param type="RichFloat" value="1" name="scale" description="Scale (cm per unit)" tooltip=""/>
  <Param type="RichBool" value="true" name="area" description="Leaf area" tooltip=""/>
 </filter>
</FilterScript>
MLX
set +e
server -i "$work/plant/plant.ply" -o "$work/out.ply" -m vc vq -s "$work/segment.mlx" -l "$work/seg.log" >"$work/server.log" 2>&1
rc=$?
set -e
check "segment script exits 0" test "$rc" = 0
[ "$rc" = 0 ] || tail -n 30 "$work/server.log"
check "output written" test -s "$work/out.ply"
check "labels equal plantscan segment" "$py" "$here/compare_ply.py" "$work/out.ply" "$work/seg/segmented.ply"
check "trait table logged" grep -q "plant: .* leaves, stem height" "$work/seg.log"
check "leaf areas logged" grep -q "leaf area (cm²): total [0-9]" "$work/seg.log"

# 3. cleaning a plant with ground: a new, smaller layer is the output
"$bin" --quiet synth --species maize --stage 0.5 --points 8000 --seed 2 --out "$work/ground"
cat >"$work/clean.mlx" <<'MLX'
<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Plant: clean point cloud">
  <Param type="RichFloat" value="0" name="voxel_size" description="Voxel size" tooltip=""/>
  <Param type="RichBool" value="true" name="ground" description="Remove ground" tooltip=""/>
  <Param type="RichEnum" value="0" name="vegetation" enum_cardinality="3" enum_val0="auto" enum_val1="always" enum_val2="never" description="Vegetation mask" tooltip=""/>
  <Param type="RichInt" value="16" name="sor_k" description="SOR neighbours" tooltip=""/>
  <Param type="RichFloat" value="2" name="sor_std" description="SOR std ratio" tooltip=""/>
  <Param type="RichFloat" value="0" name="ror_radius" description="ROR radius" tooltip=""/>
  <Param type="RichInt" value="4" name="ror_min" description="ROR min neighbours" tooltip=""/>
  <Param type="RichBool" value="false" name="all_components" description="Keep all components" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_x" description="Up X" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_y" description="Up Y" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_z" description="Up Z" tooltip=""/>
 </filter>
</FilterScript>
MLX
set +e
server -i "$work/ground/plant.ply" -o "$work/clean_out.ply" -m vc -s "$work/clean.mlx" -l "$work/clean.log" >"$work/clean_server.log" 2>&1
rc=$?
set -e
check "clean script exits 0" test "$rc" = 0
kept="$(grep -a -m1 '^element vertex' "$work/clean_out.ply" 2>/dev/null | awk '{print $3}')"
check "cleaned layer smaller than the input (${kept:-none} of 8000+)" bash -c "[ -n '$kept' ] && [ '$kept' -gt 0 ] && [ '$kept' -lt 8000 ]"
check "clean log names the ground step" grep -q "ground" "$work/clean.log"

# 4. a bad cloud: the script fails with plantscan's message, no crash
"$py" - "$work/nan.ply" <<'PY'
import sys
with open(sys.argv[1], "w") as f:
    f.write("ply\nformat ascii 1.0\nelement vertex 40\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    f.write("nan nan nan\n" * 40)
PY
set +e
server -i "$work/nan.ply" -o "$work/nan_out.ply" -s "$work/segment.mlx" -l "$work/nan.log" >"$work/nan_server.log" 2>&1
rc=$?
set -e
# meshlabserver exits with -1 (255) when a filter fails; a crash would be a
# signal (128 + n, n < 64).
check "NaN cloud: script fails, no crash (exit $rc)" bash -c "[ $rc != 0 ] && { [ $rc -lt 128 ] || [ $rc = 255 ]; }"
check "NaN cloud: filter failure reported" grep -q "Problem with filter: Plant: segment" "$work/nan_server.log" "$work/nan.log"

# 5. leaf meshes in one layer after segmentation, against `plantscan measure --meshes`
"$bin" --quiet measure "$work/plant/plant.ply" --out "$work/m" --meshes
cat >"$work/leaves.mlx" <<'MLX'
<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Plant: segment stem and leaves">
  <Param type="RichEnum" value="0" name="method" enum_cardinality="4" enum_val0="auto" enum_val1="euclidean" enum_val2="dbscan" enum_val3="kmeans" description="Method" tooltip=""/>
  <Param type="RichFloat" value="0" name="radius" description="Radius" tooltip=""/>
  <Param type="RichInt" value="0" name="min_points" description="Min points" tooltip=""/>
  <Param type="RichBool" value="true" name="clean" description="Clean first" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_x" description="Up X" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_y" description="Up Y" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_z" description="Up Z" tooltip=""/>
 </filter>
 <filter name="Plant: leaf meshes (screened Poisson)">
  <Param type="RichBool" value="true" name="use_labels" description="Use the layer's labels" tooltip=""/>
  <Param type="RichEnum" value="0" name="method" enum_cardinality="4" enum_val0="auto" enum_val1="euclidean" enum_val2="dbscan" enum_val3="kmeans" description="Method" tooltip=""/>
  <Param type="RichFloat" value="0" name="radius" description="Radius" tooltip=""/>
  <Param type="RichInt" value="0" name="min_points" description="Min points" tooltip=""/>
  <Param type="RichBool" value="true" name="clean" description="Clean first" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_x" description="Up X" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_y" description="Up Y" tooltip=""/>
  <Param type="RichFloat" value="0" name="up_z" description="Up Z" tooltip=""/>
  <Param type="RichInt" value="0" name="depth" description="Octree depth" tooltip=""/>
  <Param type="RichFloat" value="0.5" name="trim" description="Trim density" tooltip=""/>
  <Param type="RichBool" value="true" name="fill_holes" description="Fill holes" tooltip=""/>
  <Param type="RichBool" value="false" name="separate_layers" description="One layer per leaf" tooltip=""/>
  <Param type="RichFloat" value="1" name="scale" description="Scale (cm per unit)" tooltip=""/>
 </filter>
</FilterScript>
MLX
set +e
server -i "$work/plant/plant.ply" -o "$work/leaves_out.ply" -m fq fc -s "$work/leaves.mlx" -l "$work/leaves.log" >"$work/leaves_server.log" 2>&1
rc=$?
set -e
check "leaf meshes script exits 0" test "$rc" = 0
[ "$rc" = 0 ] || tail -n 30 "$work/leaves_server.log"
check "leaf meshes equal plantscan measure --meshes" "$py" "$here/compare_leaves.py" "$work/leaves_out.ply" "$work/m/leaves.ply"
check "leaf mesh areas logged" grep -q "total leaf area" "$work/leaves.log"

echo "meshlab2020: $pass passed, $fail failed"
[ "$fail" = 0 ]

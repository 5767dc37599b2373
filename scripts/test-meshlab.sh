#!/usr/bin/env bash
# plantscan's MeshLab plugin in real MeshLab runtimes (issue 7): builds the
# pymeshlab variant and runs the pytest suite in target/meshlab-venv, then
# builds the Debian 12 meshlab 2020.09 variant and runs an .mlx script through
# meshlabserver under xvfb, then builds the MeshLab 2025.07 desktop (float)
# variant, which is not run. Installs what it needs (apt, pip) on first use.
# PLANTSCAN_MESHLAB_VARIANTS="pymeshlab meshlab2020 gui" selects variants.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
variants="${PLANTSCAN_MESHLAB_VARIANTS:-pymeshlab meshlab2020 gui}"
t0=$SECONDS
# The reference CLI in the plugin's profile (release: built by the demo step
# of test-all.sh already), so both sides run the same compiled core.
profile="${PLANTSCAN_PROFILE:-release}"
cargo build -q --locked -p plantscan --profile "$profile"
prof_dir="$profile"
[ "$profile" = dev ] && prof_dir=debug
export PLANTSCAN_BIN="${CARGO_TARGET_DIR:-$root/target}/$prof_dir/plantscan" PLANTSCAN_PROFILE="$profile"
for v in $variants; do
	t=$SECONDS
	plugin="$(meshlab-plugin/build.sh "$v")"
	echo "meshlab-plugin: $v built in $((SECONDS - t)) s"
	case "$v" in
	pymeshlab)
		py=target/meshlab-venv/bin/python
		# The suite loads the fresh build itself: no installed copy beside it
		# (one left by the install check of an earlier run).
		pm_dir="$("$py" -c 'import importlib.util as u; print(u.find_spec("pymeshlab").submodule_search_locations[0])')"
		installed="$pm_dir/lib/plugins/libfilter_plantscan.so"
		if [ -f "$installed" ] && grep -q FilterPlantscanPlugin "$installed"; then rm -f "$installed"; fi
		PLANTSCAN_MESHLAB_PLUGIN="$plugin" "$py" -m pytest -q \
			-p no:cacheprovider meshlab-plugin/tests
		# `plantscan meshlab install --pymeshlab` (finds target/meshlab/pymeshlab/),
		# then a new interpreter has the filters without load_plugin.
		"$PLANTSCAN_BIN" meshlab install --pymeshlab --python "$py"
		cmp "$plugin" "$installed"
		check_dir="$(mktemp -d)"
		"$PLANTSCAN_BIN" --quiet synth --species tomato --points 6000 --seed 9 --out "$check_dir"
		"$py" - "$check_dir/plant.ply" <<'PY'
import sys
import pymeshlab
names = set(pymeshlab.filter_list())
want = {"compute_plant_cleaning", "compute_plant_segmentation", "compute_plant_traits",
        "generate_plant_leaf_meshes"}
assert want <= names, want - names
ms = pymeshlab.MeshSet()
ms.load_new_mesh(sys.argv[1])
n = ms.apply_filter("compute_plant_segmentation")["leaf_count"]
assert n >= 2, n
print(f"meshlab-plugin: installed plugin loaded without load_plugin ({n} leaves)")
PY
		rm -rf "$check_dir"
		;;
	meshlab2020)
		PLANTSCAN_MESHLAB_PLUGIN="$plugin" meshlab-plugin/tests/meshlab2020/run.sh
		;;
	gui) echo "meshlab-plugin: gui variant built, not run (no MeshLab 2025.07 desktop here)" ;;
	esac
done
echo "meshlab-plugin: $variants done in $((SECONDS - t0)) s"

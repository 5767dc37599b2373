#!/usr/bin/env bash
# Builds plantscan's MeshLab plugin for one runtime:
#
#   meshlab-plugin/build.sh pymeshlab    # PyPI pymeshlab 2025.7.post1 (MeshLab 2025.07, double)
#   meshlab-plugin/build.sh meshlab2020  # Debian 12 meshlab / meshlabserver 2020.09 (float)
#   meshlab-plugin/build.sh gui          # MeshLab 2025.07 desktop app (float; untested at run time)
#
# -> target/meshlab/<variant>/libfilter_plantscan.so
#
# Idempotent: installs only missing apt packages, fetches the MeshLab headers
# (Debian's meshlab source package, sha256-pinned) once, creates the pymeshlab
# venv once (target/meshlab-venv), and rebuilds only what changed.
# Environment: PLANTSCAN_PROFILE=release|dev (cargo profile; default release,
# which CI has already built for the demo step)..
set -euo pipefail

variant="${1:-}"
case "$variant" in
pymeshlab | gui | meshlab2020) ;;
*)
	echo "usage: $0 pymeshlab|meshlab2020|gui" >&2
	exit 2
	;;
esac

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
target="$root/target"
# Cargo's outputs (the static library, cxx headers) follow CARGO_TARGET_DIR.
cargo_target="${CARGO_TARGET_DIR:-$target}"
src_dir="$target/meshlab-src"
profile="${PLANTSCAN_PROFILE:-release}"
started=$SECONDS
log() { echo "[meshlab-plugin $variant +$((SECONDS - started))s] $*" >&2; }

# --- MeshLab headers: Debian source packages, pinned -------------------------
ML_2025_VERSION="2025.07~dfsg-4"
ML_2025_ORIG="meshlab_2025.07~dfsg.orig.tar.xz"
ML_2025_SHA256="d22c98d362f2a284e481af8dbfc272b2222f5b9c67b3cf8bec57d1c3161886f4"
ML_2020_VERSION="2020.09+dfsg1-2"
ML_2020_ORIG="meshlab_2020.09+dfsg1.orig.tar.xz"
ML_2020_SHA256="d6715352ff65caffdec0292858d4263eb0c3cbbf3b1e5c2e2bab218e3f234630"
PYMESHLAB_VERSION="2025.7.post1"

if [ "$variant" = meshlab2020 ]; then
	ml_version="$ML_2020_VERSION" ml_orig="$ML_2020_ORIG" ml_sha="$ML_2020_SHA256" ml_tree="$src_dir/2020.09"
else
	ml_version="$ML_2025_VERSION" ml_orig="$ML_2025_ORIG" ml_sha="$ML_2025_SHA256" ml_tree="$src_dir/2025.07"
fi

as_root() {
	if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi
}

# --- apt packages (only the missing ones) --------------------------------------
pkgs=(cmake g++ make qtbase5-dev libqt5opengl5-dev libeigen3-dev libglew-dev libglu1-mesa-dev xz-utils)
case "$variant" in
pymeshlab) pkgs+=(python3-venv) ;;
meshlab2020) pkgs+=(meshlab xvfb xauth libgl1-mesa-dri) ;;
gui) ;;
esac
missing=()
for p in "${pkgs[@]}"; do
	if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
		missing+=("$p")
	fi
done
if [ ${#missing[@]} -gt 0 ]; then
	log "installing ${missing[*]}"
	as_root apt-get -o DPkg::Lock::Timeout=900 update -qq >&2 || true
	as_root env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=900 \
		-o Acquire::Retries=3 install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# --- headers --------------------------------------------------------------------
mkdir -p "$src_dir"
if [ ! -f "$ml_tree/.plantscan-extracted" ]; then
	if [ ! -f "$src_dir/$ml_orig" ] || ! echo "$ml_sha  $src_dir/$ml_orig" | sha256sum -c --quiet - 2>/dev/null; then
		list=/etc/apt/sources.list.d/plantscan-meshlab-src.sources
		if ! apt-cache showsrc "meshlab=$ml_version" 2>/dev/null | grep -q "^Version: $ml_version\$"; then
			mirror="$(grep -h -m1 '^URIs:' /etc/apt/sources.list.d/debian.sources 2>/dev/null | awk '{print $2}')"
			mirror="${mirror:-http://deb.debian.org/debian}"
			log "adding deb-src for $mirror (sid, bookworm) in $list"
			as_root tee "$list" >/dev/null <<EOF
# added by plantscan meshlab-plugin/build.sh: MeshLab header sources only (deb-src, no binaries)
Types: deb-src
URIs: $mirror
Suites: sid bookworm
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
			as_root apt-get -o DPkg::Lock::Timeout=900 -o Acquire::Retries=3 update -qq >&2
		fi
		log "fetching meshlab=$ml_version source"
		(cd "$src_dir" && apt-get -o Acquire::Retries=3 source --download-only --tar-only "meshlab=$ml_version" >/dev/null 2>&1 ||
			apt-get -o Acquire::Retries=3 source --download-only --tar-only "meshlab=$ml_version" >&2)
	fi
	echo "$ml_sha  $src_dir/$ml_orig" | sha256sum -c --quiet - || {
		echo "$src_dir/$ml_orig: sha256 mismatch (expected $ml_sha)" >&2
		exit 1
	}
	rm -rf "$ml_tree"
	mkdir -p "$ml_tree"
	tar xf "$src_dir/$ml_orig" -C "$ml_tree" --strip-components=1
	touch "$ml_tree/.plantscan-extracted"
fi

# --- the host's libmeshlab-common (and Qt) to link against ---------------------
qt_libdir=""
case "$variant" in
pymeshlab)
	venv="$target/meshlab-venv"
	if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import pymeshlab, pytest, numpy' 2>/dev/null; then
		log "creating $venv (pymeshlab==$PYMESHLAB_VERSION)"
		python3 -m venv "$venv" >&2
		"$venv/bin/pip" install -q --disable-pip-version-check "pymeshlab==$PYMESHLAB_VERSION" pytest numpy >&2
	fi
	ml_libdir="$("$venv/bin/python" -c 'import os, pymeshlab; print(os.path.join(os.path.dirname(pymeshlab.__file__), "lib"))')"
	qt_libdir="$ml_libdir"
	;;
meshlab2020)
	ml_libdir="/usr/lib/$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)/meshlab"
	;;
gui)
	# No float libmeshlab-common 2025.07 is packaged: build the one from the
	# same source tree (only that library, not MeshLab).
	ml_libdir="$target/meshlab/common-2025.07-float/lib"
	if [ ! -f "$ml_libdir/libmeshlab-common.so" ]; then
		log "building libmeshlab-common 2025.07 (float) from source"
		cmake -S "$here/cmake/meshlab-common" -B "$target/meshlab/common-2025.07-float/build" \
			-DMESHLAB_SRC="$ml_tree" -DCMAKE_BUILD_TYPE=Release >/dev/null
		cmake --build "$target/meshlab/common-2025.07-float/build" -j "$(nproc)" >&2
		mkdir -p "$ml_libdir"
		cp "$target/meshlab/common-2025.07-float/build/libmeshlab-common.so" "$ml_libdir/"
	fi
	;;
esac

# --- the Rust staticlib and the cxx bridge headers -----------------------------
log "cargo build -p plantscan-meshlab ($profile)"
# Together with the CLI: one feature resolution for both, the same as the
# CLI's alone, so the core compiled for `plantscan` (test-all.sh's demo step)
# is reused instead of compiled a second time with other dependency features.
(cd "$root" && cargo build -q --locked -p plantscan-meshlab -p plantscan --profile "$profile")
prof_dir="$profile"
[ "$profile" = dev ] && prof_dir=debug
rust_lib="$cargo_target/$prof_dir/libplantscan_meshlab.a"

# --- the plugin ---------------------------------------------------------------------
build="$target/meshlab/build-$variant"
log "cmake ($build)"
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release \
	-DPLANTSCAN_VARIANT="$variant" -DMESHLAB_SRC="$ml_tree" -DMESHLAB_LIBDIR="$ml_libdir" \
	-DPLANTSCAN_QT_LIBDIR="$qt_libdir" -DPLANTSCAN_RUST_LIB="$rust_lib" \
	-DPLANTSCAN_CXXBRIDGE="$cargo_target/cxxbridge" >/dev/null
cmake --build "$build" -j "$(nproc)" -- --no-print-directory >&2
out="$target/meshlab/$variant"
mkdir -p "$out"
cp "$build/libfilter_plantscan.so" "$out/libfilter_plantscan.so.tmp"
mv "$out/libfilter_plantscan.so.tmp" "$out/libfilter_plantscan.so"

# No Rust symbol may be exported (the plugin would clash with other Rust code
# in the host otherwise).
exported="$(nm -D --defined-only "$out/libfilter_plantscan.so" | wc -l)"
rust_exported="$(nm -D --defined-only "$out/libfilter_plantscan.so" | awk '{print $3}' | grep -c -E '17h[0-9a-f]{16}E$|^_R|^rust_|cxxbridge' || true)"
if [ "$rust_exported" != 0 ]; then
	echo "$out/libfilter_plantscan.so exports $rust_exported Rust symbols" >&2
	exit 1
fi
log "built $out/libfilter_plantscan.so ($(du -h "$out/libfilter_plantscan.so" | cut -f1), $exported exported symbols, no Rust symbols)"
echo "$out/libfilter_plantscan.so"

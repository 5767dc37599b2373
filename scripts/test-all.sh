#!/usr/bin/env bash
# Installs what the test suite needs (idempotently) and runs every test.
# This is the README's test command; .ci/run calls it. Safe to re-run.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\n==> %s\n' "$*"; }

# --- toolchain -------------------------------------------------------------
if ! command -v cargo >/dev/null 2>&1; then
  echo "error: cargo not found. plantscan needs a Rust toolchain (rustup, Rust >= 1.85)." >&2
  exit 1
fi

# --- system packages (Debian 12) ---------------------------------------------
# Only what the suite needs; nothing is installed when it is already there.
need_apt=()
for pkg in pkg-config build-essential; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  say "installing Debian packages: ${need_apt[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
fi

# --- Rust: format, lints, tests ---------------------------------------------------
say "rustfmt"
cargo fmt --all -- --check

say "clippy (warnings are errors)"
cargo clippy --workspace --all-targets --locked -- -D warnings

say "tests"
cargo test --workspace --locked

say "fuzz targets build (stable)"
cargo build --manifest-path fuzz/Cargo.toml --locked 2>/dev/null || cargo build --manifest-path fuzz/Cargo.toml

say "demo runs"
cargo run --release --locked -q -p plantscan -- demo --quiet >/dev/null

bash scripts/test-colmap.sh   # COLMAP 3.8 + pycolmap 4.2.1 cross-checks (issue 6)
bash scripts/test-python.sh
say "MeshLab plugin (pymeshlab, meshlabserver)"; bash scripts/test-meshlab.sh

say "all tests passed"

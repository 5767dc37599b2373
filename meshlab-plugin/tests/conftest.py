"""Fixtures of the pymeshlab suite: the plugin loaded once, synthetic plants
written by `plantscan synth`, and `plantscan measure` run on the same files.

Environment (set by scripts/test-meshlab.sh):
  PLANTSCAN_MESHLAB_PLUGIN  the built libfilter_plantscan.so (pymeshlab variant)
  PLANTSCAN_BIN             the plantscan CLI
"""

import json
import os
import subprocess
from pathlib import Path

import pymeshlab
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _plugin() -> Path:
    p = os.environ.get("PLANTSCAN_MESHLAB_PLUGIN")
    return Path(p) if p else ROOT / "target/meshlab/pymeshlab/libfilter_plantscan.so"


def _bin() -> Path:
    p = os.environ.get("PLANTSCAN_BIN")
    return Path(p) if p else ROOT / "target/debug/plantscan"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(_bin()), "--quiet", *args], check=True, capture_output=True, text=True
    )


@pytest.fixture(scope="session")
def plugin_loaded() -> Path:
    path = _plugin()
    assert path.is_file(), f"{path} missing: run meshlab-plugin/build.sh pymeshlab"
    pymeshlab.load_plugin(str(path))
    return path


@pytest.fixture(scope="session")
def plants(tmp_path_factory) -> dict:
    """Synthetic plants (plant.ply) with `plantscan measure` beside them."""
    base = tmp_path_factory.mktemp("plants")
    out = {}
    for species, seed, points in [("tomato", 3, 12000), ("maize", 5, 12000)]:
        d = base / species
        run_cli(
            "synth",
            "--species", species,
            "--stage", "0.5",
            "--points", str(points),
            "--seed", str(seed),
            "--out", str(d),
        )
        # With leaf areas and the leaf meshes (leaves.ply, per-face `leaf`).
        run_cli("measure", str(d / "plant.ply"), "--out", str(d / "m"), "--scale", "1", "--meshes")
        run_cli("segment", str(d / "plant.ply"), "--out", str(d / "s"))
        out[species] = {
            "ply": d / "plant.ply",
            "traits": json.loads((d / "m/traits.json").read_text()),
            "leaves": d / "m/leaves.ply",
            "segmented": d / "s/segmented.ply",
            "segmentation": json.loads((d / "s/segmentation.json").read_text()),
        }
    return out


# pymeshlab 2025.7.post1 itself (no plugin loaded) segfaults when a MeshSet
# in which a filter raised is destroyed and another one is used, e.g.
#   ms = MeshSet(); ms.load_new_mesh(p)
#   ms.apply_filter("compute_scalar_by_function_per_vertex", q="x+(")  # raises
#   ms = MeshSet(); ms.load_new_mesh(p)                               # SIGSEGV
# (docs/meshlab.md). The session itself survives the error (the tests go on
# using the same MeshSet), so every MeshSet is kept alive until the end and
# the process leaves without destroying them.
_KEEP = []
_STATUS = {"code": 0}


@pytest.fixture()
def ms(plugin_loaded) -> pymeshlab.MeshSet:
    m = pymeshlab.MeshSet()
    _KEEP.append(m)
    return m


def pytest_sessionfinish(session, exitstatus):
    _STATUS["code"] = int(exitstatus)


def pytest_unconfigure(config):
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_STATUS["code"])

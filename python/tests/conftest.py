"""Shared fixtures: the CLI binary (for Python-vs-CLI comparisons) and
small synthetic plants written to disk."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _cli() -> str:
    env = os.environ.get("PLANTSCAN_BIN")
    if env:
        return env
    for prof in ("release", "debug"):
        p = ROOT / "target" / prof / "plantscan"
        if p.is_file():
            return str(p)
    found = shutil.which("plantscan")
    if not found:
        pytest.skip("no plantscan binary: cargo build --release -p plantscan")
    return found


@pytest.fixture(scope="session")
def cli():
    """Runs the plantscan CLI; returns the CompletedProcess (checked)."""
    exe = _cli()

    def run(*args, check=True):
        r = subprocess.run([exe, *map(str, args)], capture_output=True, text=True)
        if check and r.returncode != 0:
            raise AssertionError(f"plantscan {' '.join(map(str, args))}: exit {r.returncode}\n{r.stderr}")
        return r

    return run


def _untimed(t):
    t = dict(t)
    t["method"] = {k: v for k, v in t["method"].items() if k != "timings"}
    return t


@pytest.fixture(scope="session")
def untimed():
    """traits.json without wall times (the only field that differs run to
    run). Leaf areas compare exactly: the Poisson solver's parallel sums
    have fixed chunks added in order, so any thread count gives the same
    bits."""
    return _untimed


@pytest.fixture(scope="session")
def plant_files(tmp_path_factory, cli):
    """Three synthetic plants written by `plantscan synth` (20k points)."""
    d = tmp_path_factory.mktemp("plants")
    out = {}
    for species, seed in (("maize", 3), ("tomato", 5), ("chilli", 7)):
        sd = d / f"{species}.d"
        cli("-q", "synth", "--species", species, "--seed", seed, "--points", 20000, "--out", sd)
        out[species] = sd / "plant.ply"
    return out

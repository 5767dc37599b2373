"""COLMAP workspaces: read_colmap / measure_colmap against `plantscan colmap`
(and pycolmap, when scripts/test-colmap.sh has installed it), on a synthetic
workspace the project writes itself (plantscan.synth_colmap)."""

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import plantscan

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp("colmap") / "ws"
    info = plantscan.synth_colmap(ws, seed=11, points=20000)
    return ws, info


def _rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def test_read_colmap_matches_cli_analyze(workspace, cli):
    ws, info = workspace
    r = plantscan.read_colmap(ws)
    want = json.loads(cli("--json", "colmap", "analyze", ws).stdout)
    assert r["stats"] == want["stats"] and r["model"] == want["model"]
    st = r["stats"]
    assert st["images"] > 0 and st["points"] > 0
    assert [c["id"] for c in r["cameras"]] and len(r["cameras"]) == st["cameras"]
    for c in r["cameras"]:
        assert c["model"] == "PINHOLE" and len(c["params"]) == 4 and c["width"] == 640
    im = r["images"]
    assert len(im["name"]) == st["images"] and im["quaternion"].shape == (st["images"], 4)
    assert int(im["points3d"].sum()) == st["observations"]
    # centre = -Rᵀ t of cam_from_world
    for q, t, c in zip(im["quaternion"], im["translation"], im["center"]):
        np.testing.assert_allclose(-_rot(q).T @ t, c, atol=1e-9 * (1 + np.abs(c).max()))
    p = r["points3d"]
    assert p["xyz"].shape == (st["points"], 3) and p["rgb"].dtype == np.uint8
    assert int(p["track_length"].sum()) == st["observations"]
    assert p["error"].mean() == pytest.approx(st["mean_reprojection_error"], rel=1e-9)
    # The densest cloud is dense/fused.ply, read unchanged.
    cloud = r["cloud"]
    assert cloud["source"]["kind"] == "Fused"
    fused = plantscan.read_cloud(ws / "dense" / "fused.ply")
    np.testing.assert_array_equal(cloud["points"], fused.points)
    # Up from the cameras: within 5° of the true up of the random frame.
    up = np.asarray(r["up_axis"])
    assert float(np.dot(up / np.linalg.norm(up), info["up"])) > math.cos(math.radians(5))
    assert plantscan.read_colmap(ws, cloud=False)["cloud"] is None


def test_measure_colmap_equals_cli(workspace, cli, tmp_path, untimed):
    ws, info = workspace
    r = plantscan.read_colmap(ws, cloud=False)
    a, b = r["images"]["name"][0], r["images"]["name"][18]
    ca, cb = r["images"]["center"][0], r["images"]["center"][18]
    length = f"{np.linalg.norm(ca - cb) * info['cm_per_unit']:.6f}cm"
    want = json.loads(
        cli("--json", "-q", "colmap", ws, "--out", tmp_path, "--known-distance", a, b, length).stdout
    )
    got = plantscan.measure_colmap(ws, known_distance=(a, b, length))
    assert set(got) == set(want)
    for k in want:
        if k != "traits":
            assert got[k] == want[k], k
    assert untimed(got["traits"]) == untimed(want["traits"])
    assert got["scale"]["cm_per_unit"] == pytest.approx(info["cm_per_unit"], rel=1e-5)
    assert got["traits"]["units"] == "cm" and got["traits"]["plant"]["leaf_area"] > 0
    with pytest.raises(plantscan.OptionError, match="known-distance"):
        plantscan.measure_colmap(ws, known_distance=(a, "point:999999999", "1cm"))
    with pytest.raises(plantscan.OptionError, match="scale"):
        plantscan.measure_colmap(ws, scale=-2.0)
    with pytest.raises(plantscan.OptionError, match="units"):
        plantscan.measure_colmap(ws, units="inch")
    with pytest.raises(plantscan.OptionError, match="one of"):
        plantscan.measure_colmap(ws, scale=1.0, units="mm")


def test_measure_colmap_units_equals_cli(workspace, cli, tmp_path, untimed):
    ws, _ = workspace
    want = json.loads(
        cli("--json", "-q", "colmap", ws, "--out", tmp_path, "--units", "mm", "--no-clean").stdout
    )
    got = plantscan.measure_colmap(ws, units="mm", clean=False, area=False)
    assert got["scale"] == want["scale"]
    assert got["scale"]["cm_per_unit"] == 0.1 and got["scale"]["source"] == "--units mm"
    assert got["traits"]["units"] == "cm"
    for k in ("stem_height", "plant_height", "leaf_count"):
        assert got["traits"]["plant"][k] == want["traits"]["plant"][k], k


def test_read_colmap_errors(tmp_path):
    with pytest.raises(plantscan.InputError, match="no cloud found"):
        plantscan.read_colmap(tmp_path)
    ws = tmp_path / "ws"
    plantscan.synth_colmap(ws, seed=3, points=3000)
    cams = ws / "sparse" / "0" / "cameras.bin"
    cams.write_bytes(cams.read_bytes()[:30])  # truncated: the error names the file
    with pytest.raises(plantscan.InputError, match="cameras.bin"):
        plantscan.read_colmap(ws)
    with pytest.raises(plantscan.InputError, match="cameras.bin"):
        plantscan.measure_colmap(ws)


def _pycolmap_python():
    env = os.environ.get("PYCOLMAP_PYTHON")
    cand = Path(env) if env else ROOT / "target" / "pycolmap-venv" / "bin" / "python"
    return cand if cand.is_file() else None


def test_pycolmap_reads_the_same_model(workspace):
    """pycolmap (installed by scripts/test-colmap.sh into its own venv, run
    as a subprocess) reads the synthetic model with the same counts."""
    exe = _pycolmap_python()
    if exe is None:
        pytest.skip("no pycolmap venv (scripts/test-colmap.sh installs it)")
    ws, _ = workspace
    r = plantscan.read_colmap(ws, cloud=False)
    code = (
        "import json, sys, pycolmap\n"
        "r = pycolmap.Reconstruction(sys.argv[1])\n"
        "ims = sorted(r.images.items())\n"
        "print(json.dumps({'cameras': r.num_cameras(), 'images': r.num_images(),"
        " 'points': r.num_points3D(), 'observations': r.compute_num_observations(),"
        " 'names': [im.name for _, im in ims],"
        " 'centers': [list(im.projection_center()) for _, im in ims]"
        " if all(hasattr(im, 'projection_center') for _, im in ims) else None}))\n"
    )
    out = subprocess.run([str(exe), "-c", code, r["model"]], capture_output=True, text=True)
    if out.returncode != 0:
        pytest.fail(f"pycolmap failed:\n{out.stderr}")
    p = json.loads(out.stdout.strip().splitlines()[-1])
    st = r["stats"]
    assert (p["cameras"], p["images"], p["points"], p["observations"]) == (
        st["cameras"], st["images"], st["points"], st["observations"])
    assert p["names"] == r["images"]["name"]
    if p["centers"] is not None:
        np.testing.assert_allclose(np.array(p["centers"]), r["images"]["center"], rtol=1e-9, atol=1e-9)

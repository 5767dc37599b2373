import numpy as np
import pytest

import plantscan
from plantscan import interop


def test_open3d_round_trip():
    pytest.importorskip("open3d")
    a = plantscan.synth("chilli", seed=2, points=4000)
    pc = interop.to_open3d(a)
    assert len(pc.points) == len(a)
    back = interop.from_open3d(pc)
    np.testing.assert_allclose(back.points, a.points)
    np.testing.assert_allclose(back.colors, a.colors, atol=1e-6)
    assert plantscan.measure(back)["plant"]["leaf_count"] >= 1


def test_pymeshlab_round_trip():
    pytest.importorskip("pymeshlab")
    a = plantscan.synth("chilli", seed=2, points=4000)
    ms = interop.to_meshset(a)
    back = interop.from_meshset(ms)
    np.testing.assert_allclose(back.points, a.points)


def test_missing_library_message(monkeypatch):
    import sys

    # A None entry makes `import open3d` raise ImportError, installed or not.
    monkeypatch.setitem(sys.modules, "open3d", None)
    with pytest.raises(ImportError, match="pip install open3d"):
        interop.to_open3d(plantscan.Cloud(points=np.zeros((3, 3))))


def test_pycolmap_round_trip(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    ws = tmp_path / "ws"
    plantscan.synth_colmap(ws, seed=5, points=8000)
    ours = plantscan.read_colmap(ws, cloud=False)
    rec = interop.to_pycolmap(ws)
    assert isinstance(rec, pycolmap.Reconstruction)
    assert rec.num_reg_images() == ours["stats"]["registered_images"]
    assert rec.num_points3D() == ours["stats"]["points"]
    # Camera centres agree, image by image (pycolmap's own computation).
    names = ours["images"]["name"]
    for im in rec.images.values():
        k = names.index(im.name)
        np.testing.assert_allclose(
            im.projection_center(), ours["images"]["center"][k], rtol=0, atol=1e-9
        )
    # pycolmap edits the model; plantscan reads the edit back.
    drop = next(iter(rec.points3D))
    rec.delete_point3D(drop)
    back = interop.from_pycolmap(rec)
    assert back["stats"]["points"] == ours["stats"]["points"] - 1
    assert drop not in set(back["points3d"]["id"].tolist())
    np.testing.assert_allclose(back["images"]["center"], ours["images"]["center"], atol=1e-9)
    # Into a given folder: written there; a non-empty folder is refused.
    out = tmp_path / "out"
    interop.from_pycolmap(rec, out)
    assert (out / "images.bin").is_file()
    with pytest.raises(FileExistsError):
        interop.from_pycolmap(rec, out)
    # A folder without a COLMAP model: a clear error, no pycolmap call.
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises((ValueError, plantscan.PlantscanError)):
        interop.to_pycolmap(empty)

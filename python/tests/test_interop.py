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

"""Conversions to and from other point-cloud libraries, each optional: the
library is imported only when its helper is called.

* Open3D (``pip install open3d`` or ``open3d-cpu``): :func:`to_open3d`,
  :func:`from_open3d`.
* pymeshlab (``pip install pymeshlab``): :func:`to_meshset`,
  :func:`from_meshset`.
* pycolmap (``pip install pycolmap``): :func:`to_pycolmap`,
  :func:`from_pycolmap` — through COLMAP's own binary model files, which
  both sides read and write exactly (cameras, images, points3D, and the 4.x
  rigs/frames).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, Dict, Optional, Union

import numpy as np

from . import Cloud, read_colmap

__all__ = [
    "to_open3d",
    "from_open3d",
    "to_meshset",
    "from_meshset",
    "to_pycolmap",
    "from_pycolmap",
]


def _need(name: str, pip: str):
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as e:
        raise ImportError(f"this helper needs {name}: pip install {pip}") from e


def to_open3d(cloud: Cloud, colors: Optional[np.ndarray] = None):
    """An ``open3d.geometry.PointCloud`` with the cloud's points, colours and
    normals (``colors`` overrides, e.g. organ colours)."""
    o3d = _need("open3d", "open3d-cpu")
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.asarray(cloud.points, dtype=np.float64))
    c = cloud.colors if colors is None else colors
    if c is not None:
        pc.colors = o3d.utility.Vector3dVector(np.asarray(c, dtype=np.float64))
    if cloud.normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.asarray(cloud.normals, dtype=np.float64))
    return pc


def from_open3d(pc: Any) -> Cloud:
    """A :class:`plantscan.Cloud` from an ``open3d.geometry.PointCloud``."""
    pts = np.asarray(pc.points, dtype=np.float64)
    colors = np.asarray(pc.colors, dtype=np.float32) if pc.has_colors() else None
    normals = np.asarray(pc.normals, dtype=np.float64) if pc.has_normals() else None
    return Cloud(points=pts, colors=colors, normals=normals)


def to_meshset(cloud: Cloud, colors: Optional[np.ndarray] = None):
    """A ``pymeshlab.MeshSet`` holding the cloud as a vertex-only mesh (with
    normals and colours when present)."""
    ml = _need("pymeshlab", "pymeshlab")
    kw = {}
    if cloud.normals is not None:
        kw["v_normals_matrix"] = np.asarray(cloud.normals, dtype=np.float64)
    c = cloud.colors if colors is None else colors
    if c is not None:
        c = np.asarray(c, dtype=np.float64)
        kw["v_color_matrix"] = np.hstack([c, np.ones((len(c), 1))])
    m = ml.Mesh(vertex_matrix=np.asarray(cloud.points, dtype=np.float64), **kw)
    ms = ml.MeshSet()
    ms.add_mesh(m, "plantscan")
    return ms


def from_meshset(ms: Any) -> Cloud:
    """A :class:`plantscan.Cloud` from the current mesh of a
    ``pymeshlab.MeshSet`` (vertices, normals, colours)."""
    m = ms.current_mesh()
    pts = np.asarray(m.vertex_matrix(), dtype=np.float64)
    normals = None
    if m.has_vertex_normal() if hasattr(m, "has_vertex_normal") else True:
        try:
            normals = np.asarray(m.vertex_normal_matrix(), dtype=np.float64)
        except Exception:
            normals = None
    colors = None
    if m.has_vertex_color() if hasattr(m, "has_vertex_color") else True:
        try:
            colors = np.asarray(m.vertex_color_matrix(), dtype=np.float32)[:, :3]
        except Exception:
            colors = None
    return Cloud(points=pts, colors=colors, normals=normals)


def to_pycolmap(workspace: Union[str, os.PathLike]):
    """A ``pycolmap.Reconstruction`` of the sparse model plantscan finds in
    ``workspace`` (a workspace folder or a model folder such as
    ``sparse/0``; the same discovery as :func:`plantscan.read_colmap`), read
    by pycolmap from COLMAP's files. Raises ``ValueError`` when there is no
    COLMAP sparse model (e.g. a VisualSFM ``.nvm``)."""
    pycolmap = _need("pycolmap", "pycolmap")
    ws = read_colmap(workspace, cloud=False)
    model = ws["workspace"].get("sparse_model")
    if not model:
        raise ValueError(f"{workspace}: no COLMAP sparse model found (cameras, images, points3D)")
    return pycolmap.Reconstruction(str(model))


def from_pycolmap(reconstruction: Any, path: Optional[Union[str, os.PathLike]] = None) -> Dict[str, Any]:
    """:func:`plantscan.read_colmap` of a ``pycolmap.Reconstruction``: the
    model is written in COLMAP's binary format into ``path`` (a new or empty
    folder; never over an existing model) or, by default, a temporary
    folder removed afterwards, then read back by plantscan (``cloud`` = the
    model's points3D)."""
    if path is None:
        with tempfile.TemporaryDirectory(prefix="plantscan-pycolmap-") as d:
            reconstruction.write(d)
            return read_colmap(d)
    p = Path(path)
    if p.exists() and any(p.iterdir()):
        raise FileExistsError(f"{p}: not empty; from_pycolmap writes only into a new or empty folder")
    p.mkdir(parents=True, exist_ok=True)
    reconstruction.write(str(p))
    return read_colmap(p)

"""plantscan — plant traits from 3D point clouds.

Stem/leaf segmentation, leaf length/width, stem and plant height, leaf
count, from a point cloud of a plant (laser scan, SfM/phone capture).
The work is done by the Rust core (the same code as the ``plantscan``
command line), on numpy arrays:

>>> import plantscan
>>> plant = plantscan.synth(species="maize", seed=3)
>>> traits = plantscan.measure(plant.points, plant.colors)
>>> traits["plant"]["leaf_count"]  # doctest: +SKIP
7

Errors are :class:`PlantscanError` subclasses carrying the core's message:
:class:`InputError` (unreadable or unusable input), :class:`OptionError`
(invalid option), :class:`OutputError` (refused or failed write) and
:class:`InternalError` (a bug; never a crash). Long calls release the GIL
and Ctrl-C interrupts them between stages.

Optional helpers: :mod:`plantscan.interop` (Open3D, pymeshlab) and
:mod:`plantscan.dask` (many clouds on a Dask cluster).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _plantscan as _native
from ._plantscan import (
    InputError,
    InternalError,
    OptionError,
    OutputError,
    PlantscanError,
    __version__,
)

__all__ = [
    "Cloud",
    "Plant",
    "Segmentation",
    "Mesh",
    "read_cloud",
    "read_mesh",
    "write_cloud",
    "clean",
    "segment",
    "measure",
    "measure_file",
    "leaf_meshes",
    "read_colmap",
    "measure_colmap",
    "synth",
    "synth_colmap",
    "METHODS",
    "SPECIES",
    "PlantscanError",
    "InputError",
    "OptionError",
    "OutputError",
    "InternalError",
    "__version__",
]

_names = _native.names()
#: Segmentation methods accepted by :func:`segment` and :func:`measure`.
METHODS: Tuple[str, ...] = tuple(_names["methods"])
#: Species accepted by :func:`synth`.
SPECIES: Tuple[str, ...] = tuple(_names["species"])

PathArg = Union[str, "PathLike[str]"]


@dataclass
class Cloud:
    """A point cloud as numpy arrays.

    ``points`` is ``(n, 3)`` float64; ``colors`` ``(n, 3)`` float32 in
    ``[0, 1]`` or ``None``; ``normals`` ``(n, 3)`` float64 or ``None``;
    ``alpha`` ``(n,)`` float32 or ``None``; ``properties`` maps every other
    per-point attribute of the file to a 1-D array in its file type.
    ``info`` describes the read (format, dropped non-finite points, warnings).
    """

    points: np.ndarray
    colors: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None
    alpha: Optional[np.ndarray] = None
    properties: Dict[str, np.ndarray] = field(default_factory=dict)
    color_depth: str = "u8"
    info: Dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def __repr__(self) -> str:
        extra = [k for k in ("colors", "normals") if getattr(self, k) is not None]
        extra += list(self.properties)
        return f"Cloud({len(self)} points{', ' if extra else ''}{', '.join(extra)})"

    @classmethod
    def _from(cls, d: Dict[str, Any]) -> "Cloud":
        return cls(
            points=d["points"],
            colors=d.get("colors"),
            normals=d.get("normals"),
            alpha=d.get("alpha"),
            properties=dict(d.get("properties") or {}),
            color_depth=d.get("color_depth", "u8"),
            info=dict(d.get("info") or {}),
        )


@dataclass
class Plant(Cloud):
    """A synthetic plant (:func:`synth`): the cloud plus its exact truth.

    ``organ`` (uint8: 0 ground/none, 1 stem, 2 leaf, 3 outlier) and ``leaf``
    (uint32, leaf id ≥ 1 on leaf points) label every point; ``truth`` is the
    ``truth.json`` document (cm, plant frame).
    """

    organ: Optional[np.ndarray] = None
    leaf: Optional[np.ndarray] = None
    truth: Dict[str, Any] = field(default_factory=dict)


@dataclass
class Segmentation:
    """Result of :func:`segment`: ``organ`` (uint8 per input point: 0
    background/removed/noise, 1 stem, 2 leaf), ``leaf`` (uint32, leaf id
    ≥ 1 on leaf points) and ``info`` (the ``segmentation.json`` document of
    ``plantscan segment``, without the file fields)."""

    organ: np.ndarray
    leaf: np.ndarray
    info: Dict[str, Any]

    def __iter__(self):  # organ, leaf, info = plantscan.segment(...)
        return iter((self.organ, self.leaf, self.info))

    @property
    def leaf_count(self) -> int:
        """Number of leaves found."""
        return int(self.info["leaf_count"])


@dataclass
class Mesh:
    """A triangle mesh (:func:`read_mesh`): ``vertices`` ``(n, 3)`` float64,
    ``faces`` ``(m, 3)`` uint32 vertex indices, ``face_properties`` (name →
    1-D array per face, e.g. ``leaf`` in ``leaves.ply``), vertex
    ``colors``/``normals``/``properties`` as in :class:`Cloud`, ``info``."""

    vertices: np.ndarray
    faces: np.ndarray
    face_properties: Dict[str, np.ndarray] = field(default_factory=dict)
    colors: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None
    properties: Dict[str, np.ndarray] = field(default_factory=dict)
    info: Dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        return f"Mesh({len(self.vertices)} vertices, {len(self.faces)} faces)"


def _f64(a: Any, name: str) -> np.ndarray:
    if isinstance(a, Cloud):
        a = a.points
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3), got {arr.shape}")
    return arr


def _colors(c: Any) -> Optional[np.ndarray]:
    if c is None:
        return None
    arr = np.asarray(c)
    if arr.dtype.kind in "ui":
        # 8-bit (or 16-bit) integer colours, as Open3D/PIL users have them.
        top = 65535.0 if arr.max(initial=0) > 255 else 255.0
        arr = arr.astype(np.float32) / np.float32(top)
    arr = np.asarray(arr, dtype=np.float32)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"colors must have shape (n, 3), got {arr.shape}")
    return arr


def _split(points: Any, colors: Any, normals: Any):
    """Accepts a Cloud in place of points (its colours/normals are used
    unless given)."""
    if isinstance(points, Cloud):
        colors = points.colors if colors is None else colors
        normals = points.normals if normals is None else normals
    p = _f64(points, "points")
    n = None if normals is None else _f64(normals, "normals")
    return p, _colors(colors), n


def _vec3(v: Optional[Sequence[float]], name: str) -> Optional[Tuple[float, float, float]]:
    if v is None:
        return None
    t = tuple(float(x) for x in v)
    if len(t) != 3:
        raise OptionError(f"invalid option `{name}`: expected three numbers, got {v!r}")
    return t  # type: ignore[return-value]


def read_cloud(path: PathArg, non_finite: str = "drop") -> Cloud:
    """Reads a point cloud (PLY ascii/binary, PCD v0.7, XYZ/TXT/CSV/PTS).

    ``non_finite``: ``"drop"`` (default) removes points with NaN/inf
    coordinates (counted in ``info``), ``"keep"`` keeps every row in file
    order, ``"refuse"`` raises :class:`InputError`.
    """
    return Cloud._from(_native.read_cloud(str(path), non_finite))


def read_mesh(path: PathArg) -> Mesh:
    """Reads a PLY mesh (vertices, triangles, per-face properties such as
    the ``leaf`` of ``plantscan measure --meshes``'s ``leaves.ply``); other
    formats give a mesh without faces."""
    d = _native.read_mesh(str(path))
    return Mesh(
        vertices=d["points"],
        faces=d["faces"],
        face_properties=dict(d["face_properties"]),
        colors=d.get("colors"),
        normals=d.get("normals"),
        properties=dict(d.get("properties") or {}),
        info=dict(d.get("info") or {}),
    )


def write_cloud(
    path: PathArg,
    points: Any,
    colors: Any = None,
    normals: Any = None,
    properties: Optional[Dict[str, np.ndarray]] = None,
    ascii: bool = False,
) -> None:
    """Writes a cloud (format by extension: .ply binary unless ``ascii``,
    .pcd, .xyz). ``points`` may be a :class:`Cloud`; ``properties`` adds
    per-point columns (int32/uint8/uint32/float32/float64 arrays)."""
    if isinstance(points, Cloud) and properties is None:
        properties = points.properties
    p, c, n = _split(points, colors, normals)
    props = None
    if properties:
        props = {k: np.ascontiguousarray(v) for k, v in properties.items()}
    _native.write_cloud(str(path), p, c, n, props, ascii)


def clean(
    points: Any, colors: Any = None, normals: Any = None, up: Optional[Sequence[float]] = None
) -> Tuple[np.ndarray, Cloud, Dict[str, Any]]:
    """Removes ground, pot, outliers and stray components (the default
    cleaner of ``plantscan clean``).

    Returns ``(kept, cloud, report)``: the input index of every kept point
    (uint64), the cleaned :class:`Cloud` and the cleaner's report (steps,
    up axis, ground plane, spacing).
    """
    p, c, n = _split(points, colors, normals)
    kept, d, report = _native.clean(p, c, n, _vec3(up, "up"))
    return kept, Cloud._from(d), report


def segment(
    points: Any,
    colors: Any = None,
    normals: Any = None,
    *,
    method: str = "auto",
    radius: Optional[float] = None,
    min_points: Optional[int] = None,
    up: Optional[Sequence[float]] = None,
    clean: bool = True,
) -> Segmentation:
    """Cleans (unless ``clean=False``) and segments a cloud into stem and
    leaves, every input point labelled in input order.

    ``method``: ``"auto"`` (default, no parameters), ``"euclidean"`` (the
    thesis's region growing, ``radius`` = r_th), ``"dbscan"`` (``radius`` =
    eps, ``min_points`` = min_pts) or ``"kmeans"``. ``radius`` is in model
    units (default: chosen from the cloud); ``up`` is the known up direction.
    Unpacks as ``organ, leaf, info = segment(...)``.
    """
    p, c, n = _split(points, colors, normals)
    organ, leaf, info = _native.segment(
        p, c, n, method, radius, min_points, _vec3(up, "up"), clean
    )
    return Segmentation(organ, leaf, info)


def measure(
    points: Any,
    colors: Any = None,
    normals: Any = None,
    *,
    scale: Optional[float] = None,
    units: Optional[str] = None,
    up: Optional[Sequence[float]] = None,
    method: str = "auto",
    clean: bool = True,
    area: bool = True,
) -> Dict[str, Any]:
    """Cleans, segments and measures a cloud: the ``traits.json`` document of
    ``plantscan measure`` as a dict (``units``, ``plant`` traits, one entry
    per leaf in ``leaves``, ``method`` parameters/timings/notes).

    ``scale`` is centimetres per model unit, or give ``units`` (``"mm"``,
    ``"cm"``, ``"m"``); without either, lengths are in model units.
    ``area`` (default ``True``, as the CLI) fills each leaf's ``area`` and
    the plant's ``leaf_area`` from trimmed screened Poisson meshes
    (units², cm² with a scale); ``area=False`` skips that stage (``plantscan
    measure --no-area``) and leaves them ``None``.
    """
    p, c, n = _split(points, colors, normals)
    return _native.measure(p, c, n, scale, units, _vec3(up, "up"), method, clean, area)


def measure_file(
    path: PathArg,
    *,
    scale: Optional[float] = None,
    units: Optional[str] = None,
    up: Optional[Sequence[float]] = None,
    method: str = "auto",
    clean: bool = True,
    area: bool = True,
) -> Dict[str, Any]:
    """Reads and measures a cloud file exactly as ``plantscan measure PATH``
    does (same reader options, same pipeline, leaf areas unless
    ``area=False`` = ``--no-area``); returns ``traits.json`` as a dict.
    Errors name the file."""
    return _native.measure_file(
        str(path), scale, units, _vec3(up, "up"), method, clean, area
    )


def leaf_meshes(
    points: Any,
    leaf: Any,
    *,
    organ: Any = None,
    up: Optional[Sequence[float]] = None,
    depth: Optional[int] = None,
    trim: Optional[float] = None,
    min_points: Optional[int] = None,
    k: Optional[int] = None,
    fill_holes: Optional[bool] = None,
) -> List[Dict[str, Any]]:
    """Per-leaf meshes and areas: a trimmed screened Poisson surface of each
    leaf (the meshes ``plantscan measure --meshes`` writes to
    ``leaves.ply``, and the areas in ``traits.json``).

    ``leaf`` is the per-point leaf id array (uint32, ≥ 1 on leaf points) or
    the :class:`Segmentation` :func:`segment` returned — then only its
    organ-2 points are used and ``up`` defaults to the pipeline's up axis,
    exactly as :func:`measure` does; ``organ`` filters the same way for
    arrays. ``up`` (default +z) orients the normals away from the plant
    axis. ``depth`` = octree depth 2..=10 (default: from the leaf's extent
    and spacing), ``trim`` = relative density below which the surface is cut
    (default 0.5), ``min_points`` (default 20; fewer → no area),
    ``k`` neighbours for normals (default 12), ``fill_holes`` (default True).

    Returns one dict per leaf id, increasing: ``id``, ``points``,
    ``vertices`` ``(n, 3)`` float64 and ``faces`` ``(m, 3)`` uint32 (empty
    when there is no surface), ``area`` (model units², ``None`` with a
    ``reason``), ``untrimmed``, ``check`` (independent local-triangulation
    area), ``difference`` (``|area - check| / area``), ``disagree``,
    ``depth``, ``reason``.
    """
    if isinstance(leaf, Segmentation):
        if organ is None:
            organ = leaf.organ
        if up is None:
            up = (leaf.info.get("up") or {}).get("axis")
        leaf = leaf.leaf
    p = _f64(points, "points")
    lf = np.ascontiguousarray(leaf, dtype=np.uint32)
    og = None if organ is None else np.ascontiguousarray(organ, dtype=np.uint8)
    if lf.ndim != 1 or (og is not None and og.ndim != 1):
        raise InputError("leaf and organ must be 1-D arrays, one value per point")
    return _native.leaf_meshes(
        p, lf, og, _vec3(up, "up"), depth, trim, min_points, k, fill_holes
    )


def synth(
    species: str = "tomato",
    seed: int = 1,
    *,
    stage: float = 0.5,
    points: Optional[int] = None,
    leaves: Optional[int] = None,
    noise: Optional[float] = None,
    outliers: Optional[float] = None,
    holes: Optional[int] = None,
    curl: Optional[float] = None,
    ground: bool = True,
    pot: bool = False,
    random_frame: bool = False,
) -> Plant:
    """A synthetic plant with exact ground truth (``plantscan synth``).

    ``species`` is one of :data:`SPECIES`; ``stage`` in ``[0, 1]``
    (seedling to mature); ``points`` ≈ target point count; ``leaves``
    overrides the leaf count; ``noise`` (cm), ``outliers`` (fraction),
    ``holes``, ``curl`` (×preset) as in ``plantscan synth --help``.
    Coordinates are in cm (scale 1) unless ``random_frame``.
    """
    d = _native.synth(
        species, seed, stage, points, leaves, noise, outliers, holes, curl, ground, pot,
        random_frame,
    )
    base = Cloud._from(d)
    return Plant(
        points=base.points,
        colors=base.colors,
        normals=base.normals,
        alpha=base.alpha,
        properties=base.properties,
        color_depth=base.color_depth,
        organ=d["organ"],
        leaf=d["leaf"],
        truth=d["truth"],
    )


def read_colmap(workspace: PathArg, *, cloud: bool = True) -> Dict[str, Any]:
    """Opens a COLMAP (or VisualSFM) workspace as ``plantscan colmap`` does:
    a workspace folder, a model folder (``sparse/0``) or an ``.nvm`` file.

    Returns a dict:

    * ``workspace``: what discovery found (``sparse_model``, ``images_dir``,
      ``database``, ``depth_maps``, ``normal_maps``, ``clouds`` = every
      candidate cloud with its kind and point count, ...);
    * ``cloud``: the densest cloud as arrays (``points``, ``colors``,
      ``normals``, ``properties``), ``source`` (path, kind ``Fused`` /
      ``Pmvs`` / ``Sparse`` / ``NvmSparse``, points) and ``info``; ``None``
      with ``cloud=False``;
    * ``model``: where the cameras came from (``None`` without a model);
    * ``cameras``: list of ``{id, model, width, height, params}``;
    * ``images``: columns ``id``, ``name`` (list), ``camera_id``,
      ``quaternion`` ``(n, 4)`` ``qw qx qy qz`` and ``translation`` ``(n, 3)``
      of cam_from_world, ``center`` ``(n, 3)``, ``points2d``, ``points3d``
      (observation counts);
    * ``points3d``: columns ``id``, ``xyz`` ``(n, 3)``, ``rgb`` ``(n, 3)``
      uint8, ``error``, ``track_length``;
    * ``stats``: what ``colmap model_analyzer`` prints;
    * ``up``: how the up axis was chosen (cameras, checked against the
      cloud's ground plane; ``None`` without cameras or cloud), ``up_axis``;
    * ``warnings``.
    """
    return _native.read_colmap(str(workspace), cloud)


def measure_colmap(
    workspace: PathArg,
    *,
    scale: Optional[float] = None,
    known_distance: Optional[Sequence[str]] = None,
    up: Optional[Sequence[float]] = None,
    method: str = "auto",
    clean: bool = True,
    area: bool = True,
    units: Optional[str] = None,
) -> Dict[str, Any]:
    """Measures a COLMAP / VisualSFM workspace exactly as ``plantscan colmap
    WORKSPACE`` does; returns its ``colmap.json`` document (cloud used, up
    axis and its source, scale and its source, warnings, ``traits`` = the
    ``traits.json`` document).

    SfM scale is arbitrary: give ``scale`` (cm per model unit) or
    ``known_distance=(A, B, LENGTH)`` — ends ``"IMAGE_NAME"`` /
    ``"image:NAME"`` (camera centre) / ``"point:ID"`` (3D point), length
    with units, e.g. ``("img_000.jpg", "img_018.jpg", "42cm")`` — or
    ``units`` (``"mm"``, ``"cm"``, ``"m"``) for a model scaled already
    (``--units``). ``up`` overrides the cameras' up axis.
    """
    kd = None
    if known_distance is not None:
        kd = tuple(str(x) for x in known_distance)
        if len(kd) != 3:
            raise OptionError(
                f"invalid option `known_distance`: expected (A, B, LENGTH), got {known_distance!r}"
            )
    return _native.measure_colmap(
        str(workspace), scale, kd, _vec3(up, "up"), method, clean, area, units
    )


def synth_colmap(
    path: PathArg,
    species: str = "tomato",
    seed: int = 1,
    *,
    stage: float = 0.6,
    points: int = 30000,
    sparse_points: int = 800,
    per_ring: int = 12,
) -> Dict[str, Any]:
    """Writes a synthetic COLMAP workspace into ``path`` (for tests and
    tutorials): cameras on three rings (``per_ring`` each) around a
    synthetic plant in a random frame and scale, ``sparse/0`` and
    ``dense/sparse`` (binary), ``dense/fused.ply`` (the plant, ``points``
    points) with ``fused.ply.vis``, ``truth.json``. Returns ``files``,
    the true ``up`` axis and ``cm_per_unit``, and the plant ``truth``."""
    return _native.synth_colmap(
        str(path), species, seed, stage, points, sparse_points, per_ring
    )


from . import dask, interop  # noqa: E402  (light modules; their libraries load on use)

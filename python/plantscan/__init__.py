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
from typing import Any, Dict, Optional, Sequence, Tuple, Union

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
    "read_cloud",
    "write_cloud",
    "clean",
    "segment",
    "measure",
    "measure_file",
    "synth",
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
) -> Dict[str, Any]:
    """Cleans, segments and measures a cloud: the ``traits.json`` document of
    ``plantscan measure`` as a dict (``units``, ``plant`` traits, one entry
    per leaf in ``leaves``, ``method`` parameters/timings/notes).

    ``scale`` is centimetres per model unit, or give ``units`` (``"mm"``,
    ``"cm"``, ``"m"``); without either, lengths are in model units.
    """
    p, c, n = _split(points, colors, normals)
    return _native.measure(p, c, n, scale, units, _vec3(up, "up"), method, clean)


def measure_file(
    path: PathArg,
    *,
    scale: Optional[float] = None,
    units: Optional[str] = None,
    up: Optional[Sequence[float]] = None,
    method: str = "auto",
    clean: bool = True,
) -> Dict[str, Any]:
    """Reads and measures a cloud file exactly as ``plantscan measure PATH``
    does (same reader options, same pipeline); returns ``traits.json`` as a
    dict. Errors name the file."""
    return _native.measure_file(str(path), scale, units, _vec3(up, "up"), method, clean)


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


from . import dask, interop  # noqa: E402  (light modules; their libraries load on use)

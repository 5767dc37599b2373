"""Type stubs of the native module (the public API is in plantscan/__init__.py)."""

from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

class PlantscanError(Exception): ...
class InputError(PlantscanError): ...
class OptionError(PlantscanError): ...
class OutputError(PlantscanError): ...
class InternalError(PlantscanError): ...

Vec3 = Tuple[float, float, float]
F64x3 = npt.NDArray[np.float64]
F32x3 = npt.NDArray[np.float32]

def read_cloud(path: str, non_finite: str = "drop") -> Dict[str, Any]: ...
def write_cloud(
    path: str,
    points: F64x3,
    colors: Optional[F32x3] = None,
    normals: Optional[F64x3] = None,
    properties: Optional[Dict[str, np.ndarray]] = None,
    ascii: bool = False,
) -> None: ...
def clean(
    points: F64x3,
    colors: Optional[F32x3] = None,
    normals: Optional[F64x3] = None,
    up: Optional[Vec3] = None,
) -> Tuple[npt.NDArray[np.uint64], Dict[str, Any], Dict[str, Any]]: ...
def segment(
    points: F64x3,
    colors: Optional[F32x3] = None,
    normals: Optional[F64x3] = None,
    method: str = "auto",
    radius: Optional[float] = None,
    min_points: Optional[int] = None,
    up: Optional[Vec3] = None,
    clean: bool = True,
) -> Tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint32], Dict[str, Any]]: ...
def measure(
    points: F64x3,
    colors: Optional[F32x3] = None,
    normals: Optional[F64x3] = None,
    scale: Optional[float] = None,
    units: Optional[str] = None,
    up: Optional[Vec3] = None,
    method: str = "auto",
    clean: bool = True,
    area: bool = True,
) -> Dict[str, Any]: ...
def measure_file(
    path: str,
    scale: Optional[float] = None,
    units: Optional[str] = None,
    up: Optional[Vec3] = None,
    method: str = "auto",
    clean: bool = True,
    area: bool = True,
) -> Dict[str, Any]: ...
def leaf_meshes(
    points: F64x3,
    leaf: npt.NDArray[np.uint32],
    organ: Optional[npt.NDArray[np.uint8]] = None,
    up: Optional[Vec3] = None,
    depth: Optional[int] = None,
    trim: Optional[float] = None,
    min_points: Optional[int] = None,
    k: Optional[int] = None,
    fill_holes: Optional[bool] = None,
) -> List[Dict[str, Any]]: ...
def read_mesh(path: str) -> Dict[str, Any]: ...
def read_colmap(workspace: str, cloud: bool = True) -> Dict[str, Any]: ...
def measure_colmap(
    workspace: str,
    scale: Optional[float] = None,
    known_distance: Optional[Tuple[str, str, str]] = None,
    up: Optional[Vec3] = None,
    method: str = "auto",
    clean: bool = True,
    area: bool = True,
    units: Optional[str] = None,
) -> Dict[str, Any]: ...
def synth_colmap(
    path: str,
    species: str = "tomato",
    seed: int = 1,
    stage: float = 0.6,
    points: int = 30000,
    sparse_points: int = 800,
    per_ring: int = 12,
) -> Dict[str, Any]: ...
def synth(
    species: str = "tomato",
    seed: int = 1,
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
) -> Dict[str, Any]: ...
def names() -> Dict[str, List[str]]: ...

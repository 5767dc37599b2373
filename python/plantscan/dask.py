"""Many clouds on a Dask cluster: :func:`measure_many`.

One task per cloud runs :func:`plantscan.measure_file` on a worker (the
native code releases the GIL, so threaded workers run clouds in parallel);
results come back as one pandas row per cloud. Works with a
``distributed.LocalCluster`` (the default) and with any other Dask cluster,
e.g. ``dask_jobqueue.SLURMCluster`` (see docs/python.md).
"""

from __future__ import annotations

import os
import traceback
from typing import Any, Dict, Iterable, List, Optional, Sequence, Union

__all__ = ["measure_many", "traits_row"]

#: Plant-level keys of ``traits.json`` copied into the DataFrame.
PLANT_KEYS = (
    "stem_height",
    "stem_height_straight",
    "stem_length",
    "stem_diameter",
    "plant_height",
    "top_above_ground",
    "leaf_count",
    "partial_leaves",
    "leaf_area",
)


def traits_row(path: str, traits: Optional[Dict[str, Any]], error: Optional[str]) -> Dict[str, Any]:
    """One DataFrame row: path, id (file stem), status, units, the plant
    traits, mean leaf length/width, the traits.json dict and the error."""
    stem = os.path.splitext(os.path.basename(str(path)))[0]
    row: Dict[str, Any] = {"path": str(path), "id": stem}
    row["status"] = "ok" if traits is not None else "failed"
    row["units"] = traits["units"] if traits else None
    for k in PLANT_KEYS:
        row[k] = traits["plant"].get(k) if traits else None
    for k in ("length", "width"):
        vals = [l[k] for l in (traits or {}).get("leaves", []) if l.get(k) is not None]
        row[f"leaf_{k}_mean"] = sum(vals) / len(vals) if vals else None
    row["traits"] = traits
    row["error"] = error
    return row


def _measure_task(path: str, options: Dict[str, Any]) -> Dict[str, Any]:
    import plantscan

    try:
        return traits_row(path, plantscan.measure_file(path, **options), None)
    except plantscan.PlantscanError as e:
        return traits_row(path, None, f"{type(e).__name__}: {e}")
    except Exception as e:  # a worker must never lose the batch
        return traits_row(path, None, f"{type(e).__name__}: {e}\n{traceback.format_exc()}")


def measure_many(
    paths: Iterable[Union[str, "os.PathLike[str]"]],
    client: Any = None,
    *,
    n_workers: int = 2,
    threads_per_worker: int = 1,
    **options: Any,
):
    """Measures many clouds on a Dask cluster; returns a pandas DataFrame
    with one row per path, in the order given (columns: ``path``, ``id``,
    ``status`` ``ok``/``failed``, ``units``, plant traits, ``leaf_length_mean``,
    ``leaf_width_mean``, ``traits`` (the full traits.json dict), ``error``).

    A failing input gives a ``failed`` row with its error message; it never
    stops the others. ``client``: a ``distributed.Client``; without one a
    ``LocalCluster(n_workers, threads_per_worker)`` is started for the call
    and closed afterwards. ``options`` go to :func:`plantscan.measure_file`
    (``scale``, ``units``, ``up``, ``method``, ``clean``, ``area``).
    """
    import pandas as pd
    from distributed import Client, LocalCluster

    paths = [os.fspath(p) for p in paths]
    own = None
    if client is None:
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=threads_per_worker,
            processes=True,
            dashboard_address=None,
        )
        own = (cluster, Client(cluster))
        client = own[1]
    try:
        futures = client.map(_measure_task, paths, options=options, pure=False)
        rows: List[Dict[str, Any]] = client.gather(futures)
    finally:
        if own is not None:
            own[1].close()
            own[0].close()
    return pd.DataFrame(rows, columns=list(traits_row("", None, None)))

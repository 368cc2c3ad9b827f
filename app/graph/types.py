"""The navigation graph of one building (the contract between the graph builder and the router).

Everything is in the building's local (aligned) octree frame, metres. Nodes carry the clearance and headroom
of their footprint and edges the step between their ends, so every actor profile filters the same graph at
query time: an actor may use a node or edge when ``width / 2 <= clearance_m``, ``height <= headroom_m``,
``edge_step_m <= max_step_m`` and, unless stairs are allowed, ``edge_kind`` is neither stair nor transition.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

NODE_FLOOR = 0
"""``node_kind`` of a node on a storey floor (an octree cut leaf, or a square of leaf cells nearer walls)."""
NODE_STAIR = 1
"""``node_kind`` of a node on a stair flight or landing (one leaf-size cell)."""

EDGE_FLOOR = 0
"""``edge_kind`` between two floor nodes."""
EDGE_STAIR = 1
"""``edge_kind`` between two stair nodes (along or across a flight, or onto a landing)."""
EDGE_TRANSITION = 2
"""``edge_kind`` between a floor node and a stair node (the foot or the head of a flight)."""

NPZ_FORMAT_VERSION = 1


@dataclass(frozen=True)
class ClearanceRaster:
    """Leaf-resolution walkable surface of one layer (a storey floor, a stair flight or a landing).

    Arrays are indexed ``[ix, iy]``: cell ``[ix, iy]`` covers ``origin_xy_m + cell_m * [ix, ix+1) x [iy,
    iy+1)``.
    """

    storey: int
    """Storey number (flights: the lower storey; landings: the storey whose band they lie in)."""
    kind: int
    """``NODE_FLOOR`` or ``NODE_STAIR``."""
    origin_xy_m: np.ndarray
    """(2,) float64, local-frame x, y of the minimum corner of cell [0, 0] [m]."""
    cell_m: float
    """Edge of a cell (the octree leaf size) [m]."""
    clearance_m: np.ndarray
    """(nx, ny) float32, horizontal distance from the cell centre to the nearest cell centre that is not
    walkable at body height [m]; 0 where the layer is not walkable."""
    surface_z_m: np.ndarray
    """(nx, ny) float32, walking surface height [m]; NaN where the layer is not walkable."""
    headroom_m: np.ndarray
    """(nx, ny) float32, free height above the walking surface, capped [m]; 0 where not walkable."""

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.clearance_m.shape[0]), int(self.clearance_m.shape[1]))


@dataclass(frozen=True)
class NavGraph:
    """Walkable-space graph of one building in the local (aligned) octree frame."""

    node_xyz: np.ndarray
    """(n, 3) float64 [m]; x, y = node footprint centre, z = walking surface under it."""
    node_storey: np.ndarray
    """(n,) int16, storey number (stairs: the lower storey of the flight)."""
    node_kind: np.ndarray
    """(n,) int8, ``NODE_FLOOR`` or ``NODE_STAIR``."""
    node_size_m: np.ndarray
    """(n,) float32, edge of the node's square footprint (an octree cut leaf or a square of leaf cells, any
    whole number of leaves; stairs: leaf size) [m]."""
    node_clearance_m: np.ndarray
    """(n,) float32, min over the footprint of the clearance raster [m] (conservative)."""
    node_headroom_m: np.ndarray
    """(n,) float32, min over the footprint of the free height above the surface, capped [m]."""
    node_layer: np.ndarray
    """(n,) int16, index into ``clearance_rasters`` of the layer the node lies on."""
    edge_src: np.ndarray
    """(e,) int64, with ``edge_src < edge_dst``; each undirected edge once."""
    edge_dst: np.ndarray
    """(e,) int64."""
    edge_length_m: np.ndarray
    """(e,) float32, 3D distance between the node positions [m]."""
    edge_kind: np.ndarray
    """(e,) int8, ``EDGE_FLOOR``, ``EDGE_STAIR`` or ``EDGE_TRANSITION``."""
    edge_step_m: np.ndarray
    """(e,) float32, ``|dz|`` of the edge's ends [m] (for the max-step filter)."""
    edge_clearance_m: np.ndarray
    """(e,) float32, min of the node clearances of both ends [m]."""
    edge_headroom_m: np.ndarray
    """(e,) float32, min of the node headrooms of both ends [m]."""
    clearance_rasters: tuple[ClearanceRaster, ...]
    """One per layer (storey floors first, then flights and landings), for line-of-sight smoothing."""
    leaf_size_m: float
    """Octree leaf size the graph was built at [m]."""

    @property
    def n_nodes(self) -> int:
        return int(self.node_xyz.shape[0])

    @property
    def n_edges(self) -> int:
        return int(self.edge_src.shape[0])


_NODE_EDGE_FIELDS = tuple(f.name for f in fields(NavGraph) if f.name.startswith(("node_", "edge_")))
_RASTER_ARRAYS = ("origin_xy_m", "clearance_m", "surface_z_m", "headroom_m")


def assemble_graph(
    *,
    node_xyz: np.ndarray,
    node_storey: np.ndarray,
    node_kind: np.ndarray,
    node_size_m: np.ndarray,
    node_clearance_m: np.ndarray,
    node_headroom_m: np.ndarray,
    node_layer: np.ndarray,
    pair_a: np.ndarray,
    pair_b: np.ndarray,
    max_step_m: float,
    clearance_rasters: tuple[ClearanceRaster, ...],
    leaf_size_m: float,
) -> NavGraph:
    """A NavGraph from its nodes and candidate node pairs; every edge attribute follows from its ends.

    Parameters
    ----------
    pair_a, pair_b : (e,) int
        Unique unordered node pairs that touch; those whose ends differ in height by more than
        ``max_step_m`` [m] are dropped.

    Returns
    -------
    NavGraph
        Edges with ``src < dst``; a floor-stair pair is a transition; length, step, clearance and headroom
        of an edge come from its two nodes.
    """
    src, dst = np.minimum(pair_a, pair_b).astype(np.int64), np.maximum(pair_a, pair_b).astype(np.int64)
    step = np.abs(node_xyz[src, 2] - node_xyz[dst, 2])
    keep = step <= max_step_m
    src, dst, step = src[keep], dst[keep], step[keep]
    kind_src, kind_dst = node_kind[src], node_kind[dst]
    edge_kind = np.where(
        kind_src != kind_dst, EDGE_TRANSITION, np.where(kind_src == NODE_STAIR, EDGE_STAIR, EDGE_FLOOR)
    ).astype(np.int8)
    return NavGraph(
        node_xyz=node_xyz,
        node_storey=node_storey,
        node_kind=node_kind,
        node_size_m=node_size_m,
        node_clearance_m=node_clearance_m,
        node_headroom_m=node_headroom_m,
        node_layer=node_layer,
        edge_src=src,
        edge_dst=dst,
        edge_length_m=np.linalg.norm(node_xyz[src] - node_xyz[dst], axis=1).astype(np.float32),
        edge_kind=edge_kind,
        edge_step_m=step.astype(np.float32),
        edge_clearance_m=np.minimum(node_clearance_m[src], node_clearance_m[dst]),
        edge_headroom_m=np.minimum(node_headroom_m[src], node_headroom_m[dst]),
        clearance_rasters=clearance_rasters,
        leaf_size_m=leaf_size_m,
    )


def save_npz(graph: NavGraph, path: Path) -> None:
    """Write ``graph`` to one compressed ``.npz`` file (``DIR/graph.npz``); :func:`load_npz` reads it back."""
    arrays: dict[str, np.ndarray] = {name: getattr(graph, name) for name in _NODE_EDGE_FIELDS}
    arrays["format_version"] = np.array(NPZ_FORMAT_VERSION)
    arrays["leaf_size_m"] = np.array(graph.leaf_size_m)
    arrays["raster_meta"] = np.array(
        [(r.storey, r.kind, r.cell_m) for r in graph.clearance_rasters], dtype=np.float64
    ).reshape(-1, 3)
    for index, raster in enumerate(graph.clearance_rasters):
        for name in _RASTER_ARRAYS:
            arrays[f"raster{index}_{name}"] = getattr(raster, name)
    with open(path, "wb") as out:
        np.savez_compressed(out, **arrays)  # type: ignore[arg-type]  # numpy stubs type **kwds as allow_pickle


def load_npz(path: Path) -> NavGraph:
    """Read a graph written by :func:`save_npz`.

    Raises
    ------
    ValueError
        If the file was written by an incompatible version of octonav or misses an array.
    """
    with np.load(path, allow_pickle=False) as data:
        version = int(data["format_version"]) if "format_version" in data else -1
        if version != NPZ_FORMAT_VERSION:
            raise ValueError(
                f"{path}: graph format version {version}, expected {NPZ_FORMAT_VERSION}; "
                "re-run `octonav process`"
            )
        rasters = tuple(
            ClearanceRaster(
                storey=int(storey),
                kind=int(kind),
                cell_m=float(cell_m),
                **{name: data[f"raster{index}_{name}"] for name in _RASTER_ARRAYS},
            )
            for index, (storey, kind, cell_m) in enumerate(data["raster_meta"])
        )
        arrays = {name: data[name] for name in _NODE_EDGE_FIELDS}
        return NavGraph(**arrays, clearance_rasters=rasters, leaf_size_m=float(data["leaf_size_m"]))

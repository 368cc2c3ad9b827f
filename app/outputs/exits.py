"""Exits: floor nodes at openings in the building's outer boundary, so an outdoor network can link to them.

Derived from the processed building only (graph rasters and occupied leaves, never a generator's truth). Per
storey floor layer, on its leaf-resolution grid:

1. *Blocked* cells: occupied leaves (any class) in the body band ``band_m`` above the floor, projected to xy.
   A door opening is free over the whole band; a window keeps its sill (and a wall its full height) in it.
2. *Envelope*: blocked or walkable cells, closed morphologically with a disc of diameter ``max_door_m``
   (so door gaps are bridged), holes filled. Everything outside it is *outside*.
3. *Openings*: free envelope cells that touch the outside, grouped into connected pieces; a piece narrower
   than ``min_width_m`` is a scan pinhole, not a door.
4. An opening is an exit when walkable cells lie within ``max_wall_m`` of it through free cells (the depth
   of the door reveal); the floor node holding the reached walkable cell closest to the opening's middle is
   the exit node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from app.frame import cells_containing, cells_covering, length_in_cells
from app.graph.types import NODE_FLOOR, ClearanceRaster, NavGraph

_CROSS = ndimage.generate_binary_structure(2, 1)
_SQUARE = ndimage.generate_binary_structure(2, 2)


@dataclass(frozen=True)
class Exits:
    """Exit openings of a building, local frame."""

    node: np.ndarray
    """(k,) int64, the exit node (a floor node) of each opening."""
    storey: np.ndarray
    """(k,) int16, storey of the exit node."""
    width_m: np.ndarray
    """(k,) float64, width of the opening along the building's boundary [m]."""
    xyz_m: np.ndarray
    """(k, 3) float64, position of the exit node [m]."""
    nodes: tuple[np.ndarray, ...]
    """Per opening, every floor node that covers a walkable cell reached from it."""

    def __len__(self) -> int:
        return int(self.node.shape[0])


def _grid(
    raster: ClearanceRaster, pad: int, blocker_xyz_m: np.ndarray, band_m: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Walkable and blocked masks of one floor layer, padded by ``pad`` cells on every side."""
    walkable = np.pad(raster.clearance_m > 0, pad)
    blocked = np.zeros_like(walkable)
    floor_z = float(np.nanmedian(raster.surface_z_m[raster.clearance_m > 0]))
    in_band = (blocker_xyz_m[:, 2] >= floor_z + band_m[0]) & (blocker_xyz_m[:, 2] <= floor_z + band_m[1])
    ij = cells_containing(blocker_xyz_m[in_band, :2], raster.origin_xy_m, raster.cell_m) + pad
    inside = np.all((ij >= 0) & (ij < np.array(walkable.shape)), axis=1)
    blocked[ij[inside, 0], ij[inside, 1]] = True
    return walkable, blocked & ~walkable


def _outside(occupied: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells outside the closed, hole-filled envelope of ``occupied`` (closing by distance transforms)."""
    dilated = ndimage.distance_transform_edt(~occupied) <= radius_cells
    closed = ndimage.distance_transform_edt(dilated) > radius_cells
    return ~ndimage.binary_fill_holes(closed | occupied)


def find_exits(
    graph: NavGraph,
    blocker_xyz_m: np.ndarray,
    *,
    band_m: tuple[float, float] = (0.3, 1.8),
    max_door_m: float = 2.5,
    max_wall_m: float = 0.6,
    min_width_m: float = 0.6,
) -> Exits:
    """Floor nodes at exterior door openings.

    Parameters
    ----------
    graph : NavGraph
        The building's navigation graph (its floor layer rasters and floor nodes).
    blocker_xyz_m : (m, 3) float
        Centres of occupied leaves in the local frame [m] (at least those within the band of each floor).
    band_m : (float, float)
        Heights above the floor whose occupied leaves block an opening [m]; below the head of a door.
    max_door_m : float
        Widest opening bridged when the envelope is closed [m].
    max_wall_m : float
        Deepest door reveal (wall thickness plus the scan's shadow) between outside and walkable floor [m].
    min_width_m : float
        Narrowest opening that counts as a door [m].

    Returns
    -------
    Exits
        One entry per exit opening, sorted by storey then x, y.
    """
    blocker_xyz_m = np.asarray(blocker_xyz_m, dtype=np.float64).reshape(-1, 3)
    found: list[_Exit] = []
    for layer, raster in enumerate(graph.clearance_rasters):
        if raster.kind != NODE_FLOOR or not (raster.clearance_m > 0).any():
            continue
        cell = raster.cell_m
        radius, depth = length_in_cells(max_door_m / 2, cell), max(1, cells_covering(max_wall_m, cell))
        pad = math.ceil(radius) + depth + 2
        walkable, blocked = _grid(raster, pad, blocker_xyz_m, band_m)
        outside = _outside(walkable | blocked, radius)
        free = ~blocked & ~outside
        labels, _ = ndimage.label(free & ndimage.binary_dilation(outside, _CROSS), _SQUARE)
        nodes = _LayerNodes.of(graph, layer, pad)
        for index, piece in enumerate(ndimage.find_objects(labels), start=1):
            width_m = float(max(s.stop - s.start for s in piece) * cell)
            if width_m < min_width_m:
                continue
            cells = _reached_walkable(labels, index, piece, depth, free, walkable)
            middle = np.argwhere(labels[piece] == index).mean(axis=0) + [s.start for s in piece] + 0.5
            exit_ = _exit_of(cells, middle, nodes, storey=int(raster.storey), width_m=width_m)
            if exit_ is not None:
                found.append(exit_)
    found.sort(key=lambda item: (item.storey, *graph.node_xyz[item.node, :2]))
    node = np.array([f.node for f in found], dtype=np.int64)
    return Exits(
        node=node,
        storey=np.array([f.storey for f in found], dtype=np.int16),
        width_m=np.array([f.width_m for f in found], dtype=np.float64),
        xyz_m=graph.node_xyz[node].reshape(-1, 3),
        nodes=tuple(f.nodes for f in found),
    )


@dataclass(frozen=True)
class _Exit:
    """One exit opening as :func:`find_exits` finds it (an entry of :class:`Exits`)."""

    storey: int
    node: int
    width_m: float
    nodes: np.ndarray


@dataclass(frozen=True)
class _LayerNodes:
    """The floor nodes of one graph layer on the layer's padded grid."""

    index: np.ndarray
    """(k,) int64, the nodes."""
    ij: np.ndarray
    """(k, 2) float64, each node's centre [cells]."""
    half: np.ndarray
    """(k,) float64, half each node's side [cells]."""

    @classmethod
    def of(cls, graph: NavGraph, layer: int, pad: int) -> _LayerNodes:
        """The floor nodes of ``layer`` on its raster padded by ``pad`` cells."""
        raster = graph.clearance_rasters[layer]
        index = np.flatnonzero((graph.node_kind == NODE_FLOOR) & (graph.node_layer == layer))
        ij = length_in_cells(graph.node_xyz[index, :2] - raster.origin_xy_m, raster.cell_m) + pad
        half = length_in_cells(graph.node_size_m[index].astype(np.float64), raster.cell_m) / 2
        return cls(index=index, ij=ij, half=half)


def _reached_walkable(
    labels: np.ndarray,
    index: int,
    piece: tuple[slice, ...],
    depth: int,
    free: np.ndarray,
    walkable: np.ndarray,
) -> np.ndarray:
    """(m, 2) float64, centres [cells] of the walkable cells that opening ``index`` of ``labels`` (in its
    box ``piece``) reaches through ``free`` cells, as deep as a door reveal (``depth`` cells), within a
    window around it."""
    window = tuple(slice(max(0, s.start - depth), s.stop + depth) for s in piece)
    seed = labels[window] == index
    passable = free[window] | seed
    reached = ndimage.binary_dilation(seed, _CROSS, iterations=depth, mask=passable) & walkable[window]
    if not reached.any():
        return np.zeros((0, 2))
    return np.argwhere(reached) + [w.start for w in window] + 0.5


def _exit_of(
    cells: np.ndarray, middle: np.ndarray, nodes: _LayerNodes, *, storey: int, width_m: float
) -> _Exit | None:
    """The exit of an opening whose reached walkable ``cells`` (:func:`_reached_walkable`) floor nodes
    cover: the node holding the cell nearest to the opening's ``middle`` [cells]; None when no node covers
    any."""
    covering = np.all(np.abs(cells[:, None, :] - nodes.ij[None, :, :]) <= nodes.half[None, :, None], axis=2)
    touched = nodes.index[covering.any(axis=0)]
    if touched.size == 0:
        return None
    nearest = cells[np.argmin(np.linalg.norm(cells - middle, axis=1))]
    owner = np.all(np.abs(nearest - nodes.ij) <= nodes.half[:, None], axis=1)
    node = int(nodes.index[np.flatnonzero(owner)[0]]) if owner.any() else int(touched[0])
    return _Exit(storey=storey, node=node, width_m=width_m, nodes=touched)


def exits_feature_collection(exits: Exits, xyz_out: np.ndarray, crs: str | None = None) -> dict[str, Any]:
    """GeoJSON FeatureCollection of exits: one Point per exit node at ``xyz_out`` ((k, 3), output CRS)."""
    features = [
        {
            "type": "Feature",
            "id": int(node),
            "geometry": {"type": "Point", "coordinates": [round(float(v), 8) for v in xyz]},
            "properties": {
                "node_id": int(node),
                "storey": int(storey),
                "width_m": round(float(width), 2),
                "node_ids": [int(n) for n in nodes],
            },
        }
        for node, storey, width, xyz, nodes in zip(
            exits.node,
            exits.storey,
            exits.width_m,
            np.asarray(xyz_out).reshape(-1, 3),
            exits.nodes,
            strict=True,
        )
    ]
    collection: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    if crs is not None:
        collection["crs_name"] = crs
    return collection

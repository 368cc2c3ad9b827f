"""The octree cut above a storey floor (thesis 3.3.1) and the floor's layer.

The octree is cut at the first leaf row above the body's lowest height whose index divides by
``cut_multiple`` (8 in the thesis): there the empty leaves are as large as the free space allows and tile the
floor. Each cut leaf (split to at most ``max_node_size_m``) is one node when its whole footprint is standable
and its headroom and clearance are nearly uniform (:func:`app.graph.cover.floor_nodes`), so open space gets
few large nodes and only surroundings of obstacles are detailed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.config import GraphConfig
from app.graph.types import NODE_FLOOR
from app.graph.walkable import ColumnRule, HoleRule, Layer, LeafColumns, measure_layer
from app.octree.morton import decode
from app.octree.types import EmptyLeaves, OctreeFrame


@dataclass(frozen=True)
class EmptyBoxes:
    """Empty leaves as deepest-level cell boxes: ``[ijk, ijk + size)``."""

    ijk: np.ndarray
    """(m, 3) int32, minimum cell."""
    size: np.ndarray
    """(m,) int64, edge in cells."""
    top: np.ndarray
    """(m,) int32, first row above the box."""


def empty_boxes(empty: EmptyLeaves, depth: int) -> EmptyBoxes:
    """Decode the empty leaves once for all cuts."""
    size = np.left_shift(1, depth - empty.levels.astype(np.int64))
    ijk = decode(empty.codes) * size[:, None].astype(np.int32)
    return EmptyBoxes(ijk=ijk, size=size, top=ijk[:, 2] + size.astype(np.int32))


def cut_row(
    floor_z_m: float,
    frame: OctreeFrame,
    *,
    body_bottom_m: float,
    multiple: int,
    max_multiple: int | None = None,
) -> int:
    """Deepest-level row of the cut above a floor: the first row starting ``body_bottom_m`` or more above the
    floor whose index divides by ``multiple``; with ``max_multiple``, the row among the next ``max_multiple``
    ones whose index divides by the largest power of two up to ``max_multiple``.

    An empty leaf of edge ``s`` cells starts at a row divisible by ``s``, so a cut at a row divisible by 8
    only (the thesis's rule) never meets a leaf larger than 8 cells: half the floors of a building would get
    0.4 m nodes at most, however open. The walkability of every node comes from the rasters
    (:func:`app.graph.cover.floor_nodes`), not from the cut height, so the cut may sit a little higher where
    larger leaves start.

    Examples
    --------
    >>> f = OctreeFrame(origin=np.zeros(3), leaf_size_m=0.05, depth=8)
    >>> cut_row(1.0, f, body_bottom_m=0.1, multiple=8)     # row 22 starts at 1.1 m; 24 is the next multiple
    24
    >>> cut_row(1.0, f, body_bottom_m=0.1, multiple=8, max_multiple=32)   # 32 divides by 32
    32
    """
    first = frame.row_at_or_above(floor_z_m + body_bottom_m)
    row = -(-first // multiple) * multiple
    if max_multiple is None or max_multiple <= multiple:
        return row
    step = max_multiple
    while step > multiple:  # the first row with the largest divisor within reach
        best = -(-first // step) * step
        if best < first + max_multiple:
            return best
        step //= 2
    return row


def cut_blocks(
    boxes: EmptyBoxes, k_cut: int, origin_cell: tuple[int, int], shape: tuple[int, int], max_cells: int
) -> tuple[np.ndarray, np.ndarray]:
    """Cut leaves inside a window, split to at most ``max_cells``.

    Returns
    -------
    corner : (b, 2) int64
        Window-local (ix, iy) of each block's minimum cell.
    size : (b,) int64
        Block edge [cells] (a power of two).
    """
    rows = np.flatnonzero((boxes.ijk[:, 2] <= k_cut) & (boxes.top > k_cut))
    size = boxes.size[rows]
    corner = boxes.ijk[rows, :2].astype(np.int64) - np.asarray(origin_cell, dtype=np.int64)
    hit = (
        (corner[:, 0] < shape[0])
        & (corner[:, 0] + size > 0)
        & (corner[:, 1] < shape[1])
        & (corner[:, 1] + size > 0)
    )
    corner, size = corner[hit], size[hit]
    big = size > max_cells
    if big.any():
        per_side = size[big] // max_cells
        counts = per_side**2
        first = np.repeat(np.cumsum(counts) - counts, counts)
        rank = np.arange(int(counts.sum())) - first
        side = np.repeat(per_side, counts)
        split = np.repeat(corner[big], counts, axis=0) + max_cells * np.stack(
            [rank // side, rank % side], axis=1
        )
        corner = np.concatenate([corner[~big], split])
        size = np.concatenate([size[~big], np.full(split.shape[0], max_cells, dtype=np.int64)])
    inside = (corner >= 0).all(axis=1) & (corner[:, 0] < shape[0]) & (corner[:, 1] < shape[1])
    return corner[inside], size[inside]


def floor_layer(
    columns: LeafColumns, *, storey: int, floor_z_m: float, block_cells: int, cfg: GraphConfig
) -> Layer | None:
    """The layer of one storey floor, on a window around its surface leaves aligned to ``block_cells``.

    Returns None when the storey has no surface leaves at all.
    """
    frame = columns.frame
    band = columns.select(
        (0, 0),
        (2**frame.depth, 2**frame.depth),
        floor_z_m - cfg.surface_band_m,
        floor_z_m + cfg.surface_band_m,
    )
    near = band[columns.is_surface[band]]
    if near.size == 0:
        return None
    ij = columns.full.ijk[near, :2]
    lo = (ij.min(axis=0).astype(np.int64) // block_cells) * block_cells
    hi = -(-(ij.max(axis=0).astype(np.int64) + 1) // block_cells) * block_cells
    shape = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    holes = HoleRule(
        min_headroom_m=cfg.min_headroom_m,
        slab_thickness_m=cfg.slab_thickness_m,
        window_cells=columns.frame.window_cells(cfg.hole_window_m),
        min_share=cfg.hole_min_share,
        span_cells=columns.frame.cells(cfg.hole_span_m),
    )
    return measure_layer(
        columns,
        kind=NODE_FLOOR,
        storey=storey,
        origin_cell=(int(lo[0]), int(lo[1])),
        own=np.ones(shape, dtype=bool),
        ref_z_m=np.full(shape, floor_z_m, dtype=np.float32),
        band_m=cfg.surface_band_m,
        flat=True,
        rule=ColumnRule.from_config(cfg, columns.frame),
        holes=holes,
    )

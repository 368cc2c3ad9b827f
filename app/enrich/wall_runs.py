"""Walls from vertical runs of leaves, without storeys: the part of :mod:`app.enrich.walls` that holds when
a storey, its floor or its ceiling was not found.

A wall runs from a floor up to a ceiling in every column it crosses, at any orientation. Per xy column, with
its 8 neighbours (a face spread over two columns, the empty leaves of a sparse scan), the occupied cells
form vertical runs, bridging empty stretches up to ``max_run_gap_m`` (glass); a wall's run reaches from the
floor's leaves beside it to the ceiling's, at least ``min_wall_height_m``. Furniture beside a wall shares
the wall's run through its neighbours, so the column's own upright leaves (not floor or ceiling, which lie
flat) must reach both ends of the run, within ``wall_end_tolerance_m``, and cover ``min_run_cover`` of it:
a cabinet stops well below the ceiling, a doorway's column holds only the lintel at the top, a table top
only a thin slab. Nothing here reads the storeys, so a wall in a storey whose floor or ceiling went
undetected is still a wall; the price is the wall above a cupboard, whose own leaves miss the floor (the
storey-based tests of :mod:`app.enrich.walls` take it where the storey is known).
"""

from __future__ import annotations

import numpy as np

from app.arrays import column_bounds
from app.config import WallConfig
from app.enrich.normals import ORIENT_HORIZONTAL
from app.frame import OctreeFrame, cells_within, length_in_cells, length_of_cells

#: largest 3D grid of cells handled at once; finer leaves are merged in blocks of 2, 3, ... per axis
MAX_GRID_CELLS = 24_000_000


def run_walls(ijk: np.ndarray, orientation: np.ndarray, available: np.ndarray, *, frame: OctreeFrame,
              cfg: WallConfig) -> np.ndarray:
    """(n,) bool: available leaves on a vertical run from a floor to a ceiling (see the module docstring).

    Parameters
    ----------
    ijk : (n, 3) int32
        Deepest-level cell coordinates of the full leaves.
    orientation : (n,) int8
        ``ORIENT_*`` code of each leaf.
    available : (n,) bool
        Leaves still to classify (not floor or ceiling); every leaf makes the runs, only these are labelled.
    frame : OctreeFrame
        The octree's frame (leaf size).
    cfg : WallConfig

    Returns
    -------
    (n,) bool
    """
    n = len(ijk)
    out = np.zeros(n, dtype=bool)
    if n == 0 or not available.any():
        return out
    cells = ijk.astype(np.int64)
    low, high = column_bounds(cells)
    cells -= low
    span = high - low + 1
    factor = 1
    while np.prod(-(-span // factor) + 2) > MAX_GRID_CELLS:
        factor += 1
    cells = cells // factor + 1  # one empty cell of padding round the grid
    shape = tuple(int(s) for s in -(-span // factor) + 2)
    cell_m = frame.length_m(factor)
    occupied = np.zeros(shape, dtype=bool)
    occupied[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    own = np.zeros(shape, dtype=bool)
    mine = available & (orientation != ORIENT_HORIZONTAL)
    own[cells[mine, 0], cells[mine, 1], cells[mine, 2]] = True
    union = occupied.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                union[1:-1, 1:-1] |= occupied[1 + di:shape[0] - 1 + di, 1 + dj:shape[1] - 1 + dj]
    del occupied
    nk = shape[2]
    dtype = np.int16 if 2 * nk < np.iinfo(np.int16).max else np.int32  # half the memory of int32
    index = np.arange(nk, dtype=dtype)
    # bridge the short empty stretches of a run (a glass wall returns only some of the beams)
    gap_cells = cells_within(cfg.max_run_gap_m, cell_m)
    if gap_cells > 0:
        last = np.maximum.accumulate(np.where(union, index, dtype(-nk)), axis=2)
        after = np.minimum.accumulate(np.where(union, index, dtype(2 * nk))[:, :, ::-1], axis=2)[:, :, ::-1]
        union |= after.astype(np.int32) - last - 1 <= gap_cells
        del last, after
    # the leaves' runs only: first and last cell of the run through each leaf's cell, in its own column
    below = np.maximum.accumulate(np.where(union, dtype(-1), index), axis=2)
    bottom = below[cells[:, 0], cells[:, 1], cells[:, 2]] + 1
    del below
    above = np.minimum.accumulate(np.where(union, dtype(nk), index)[:, :, ::-1], axis=2)[:, :, ::-1]
    top = above[cells[:, 0], cells[:, 1], cells[:, 2]] - 1
    del above, union
    count = np.cumsum(own, axis=2, dtype=dtype)
    own_cells = count[cells[:, 0], cells[:, 1], top] - count[cells[:, 0], cells[:, 1], bottom - 1]
    del count
    highest = np.maximum.accumulate(np.where(own, index, dtype(-1)), axis=2)
    own_top = highest[cells[:, 0], cells[:, 1], top]
    del highest
    lowest = np.minimum.accumulate(np.where(own, index, dtype(nk))[:, :, ::-1], axis=2)[:, :, ::-1]
    own_bottom = lowest[cells[:, 0], cells[:, 1], bottom]
    del lowest
    length = top.astype(np.int64) - bottom + 1
    tolerance = length_in_cells(cfg.wall_end_tolerance_m, cell_m)
    wall = ((length_of_cells(length, cell_m) >= cfg.min_wall_height_m) & (own_top >= top - tolerance)
            & (own_bottom <= bottom + tolerance) & (own_cells >= cfg.min_run_cover * length))
    return wall & available

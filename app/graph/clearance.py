"""Clearance: horizontal distance to the nearest cell that is not walkable at body height (thesis 3.3.1
"distance transform", on floors and, beyond the thesis, on stairs).

A cell is free for the body when it is standable and nothing occupies its column between ``body_bottom_m``
and ``body_top_m`` above its surface; walls, furniture, a table top and a low soffit are obstacles, a door
opening under its lintel is not. Layers meet where a flight starts and ends: the first treads are open space
for someone on the floor in front of them and the floor is open space for someone on the flight, so each
layer's free mask takes in the free cells of the layers it meets within ``join_height_m`` of its own expected
surface (a flight only beyond its measured surface near its two ends: elsewhere the sides of a flight are
its edges).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import ndimage

from app.frame import count_cells, length_in_cells
from app.graph.types import NODE_FLOOR
from app.graph.walkable import Layer


def clearance_m(free: np.ndarray, *, cell_m: float, obstacle_offset: np.ndarray | None = None) -> np.ndarray:
    """Distance from each free cell centre to the nearest non-free cell (outside the raster counts as
    non-free).

    Parameters
    ----------
    free : (nx, ny) bool
    cell_m : float
        Cell edge [m].
    obstacle_offset : (nx, ny, 2) float, optional
        Where within each non-free cell the obstacle lies, relative to the cell centre [cells, within
        -0.5 .. 0.5]; the default (and NaN) is the centre. The nearest non-free cell is found by centre
        distance (``scipy.ndimage.distance_transform_edt``), then the distance is measured to its obstacle.

    Returns
    -------
    (nx, ny) float32
        0 on non-free cells [m].

    Examples
    --------
    >>> clearance_m(np.ones((1, 5), bool), cell_m=0.1).astype(float).round(2).tolist()   # a corridor
    [[0.1, 0.1, 0.1, 0.1, 0.1]]
    >>> clearance_m(np.ones((5, 5), bool), cell_m=0.1)[2].astype(float).round(2).tolist()
    [0.1, 0.2, 0.3, 0.2, 0.1]
    """
    padded = np.pad(free, 1, constant_values=False)
    if obstacle_offset is None:
        distance = ndimage.distance_transform_edt(padded, sampling=cell_m)
        return distance[1:-1, 1:-1].astype(np.float32)
    nearest = ndimage.distance_transform_edt(padded, return_distances=False, return_indices=True)
    offset = np.zeros(padded.shape + (2,), dtype=np.float32)
    offset[1:-1, 1:-1] = np.clip(np.nan_to_num(obstacle_offset, nan=0.0), -0.5, 0.5)
    gap = nearest - np.indices(padded.shape) + np.moveaxis(offset[nearest[0], nearest[1]], -1, 0)
    distance = np.where(padded, np.hypot(gap[0], gap[1]) * cell_m, 0.0)
    return distance[1:-1, 1:-1].astype(np.float32)


RUN_SHARE = 0.6
"""A run's middle is a passage where its clearance is at least this share of half the run (a gap at 45
degrees to the axes: 0.71)."""


def _free_run(free: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells from each cell back to the last and on to the next non-free cell along ``axis`` (int64 each)."""
    n = free.shape[axis]
    index = np.arange(n).reshape((-1, 1) if axis == 0 else (1, -1))
    index = np.broadcast_to(index, free.shape)
    last = np.maximum.accumulate(np.where(free, -1, index), axis=axis)
    flipped = np.flip(np.where(free, n, index), axis=axis)
    following = np.flip(np.minimum.accumulate(flipped, axis=axis), axis=axis)
    return index - last, following - index


def ridge_cells(clearance: np.ndarray, *, tolerance_m: float) -> np.ndarray:
    """Cells on a clearance ridge: along x or along y at least as clear as both neighbours and clearer than
    one of them, all by more than ``tolerance_m``.

    Returns
    -------
    (nx, ny) bool

    Examples
    --------
    >>> corridor = clearance_m(np.ones((3, 4), bool), cell_m=0.1)
    >>> ridge_cells(corridor, tolerance_m=0.01)[:, 1].tolist()
    [False, True, False]
    """
    c = np.pad(clearance, 1, constant_values=0.0)
    centre = c[1:-1, 1:-1]
    ridge = np.zeros(clearance.shape, dtype=bool)
    for lo, hi in ((c[:-2, 1:-1], c[2:, 1:-1]), (c[1:-1, :-2], c[1:-1, 2:])):
        ridge |= (
            (centre >= lo - tolerance_m)
            & (centre >= hi - tolerance_m)
            & ((centre > lo + tolerance_m) | (centre > hi + tolerance_m))
        )
    return ridge & (centre > 0)


def passage_middles(
    free: np.ndarray, *, max_width_cells: int, clearance_cells: np.ndarray | None = None
) -> np.ndarray:
    """Middle cells of free runs along x or y narrower than ``max_width_cells``: door openings and gaps.

    In a Manhattan-aligned building the width of a door or of a gap between obstacles is the length of the
    free run across it; its one or two middle cells carry the highest clearance an actor can pass with.

    Parameters
    ----------
    free : (nx, ny) bool
    max_width_cells : int
    clearance_cells : (nx, ny) float, optional
        Clearance of every cell [cells]. When given, a run's middle counts only where the run sets the
        clearance: at least ``RUN_SHARE`` of half the run. A notch in a ragged wall face makes a short run
        along the wall whose middle is a cell from the wall; that is no passage.

    Returns
    -------
    (nx, ny) bool

    Examples
    --------
    >>> free = np.ones((6, 15), bool); free[:, 7] = False; free[1:5, 7] = True   # a 4-cell door along x
    >>> passage_middles(free, max_width_cells=6)[:, 7].tolist()
    [False, False, True, True, False, False]
    >>> int(passage_middles(free, max_width_cells=6).sum())
    2
    >>> notch = np.ones((12, 12), bool); notch[:, 0] = False; notch[[2, 9], 1] = False   # a ragged wall
    >>> int(passage_middles(notch, max_width_cells=10)[3:9].sum())   # the 6-cell run between the bumps
    2
    >>> clear = clearance_m(notch, cell_m=1.0)
    >>> int(passage_middles(notch, max_width_cells=10, clearance_cells=clear)[3:9].sum())
    0
    """
    middles = np.zeros(free.shape, dtype=bool)
    for axis in (0, 1):
        back, ahead = _free_run(free, axis)
        width = back + ahead - 1
        middle = free & (width < max_width_cells) & (np.abs(back - ahead) <= 1)
        if clearance_cells is not None:
            middle &= clearance_cells >= RUN_SHARE * width / 2
        middles |= middle
    return middles


def narrow_lines(
    free: np.ndarray,
    *,
    cell_m: float,
    below_m: float,
    tolerance_m: float | None = None,
    min_clearance_m: float = 0.0,
) -> np.ndarray:
    """Middles of passages narrower than ``2 * below_m`` (:func:`passage_middles`) and the clearance ridges
    leading into them from both sides, up to ``below_m`` away: where an actor as wide as the passage must
    walk, so the graph keeps these lines at leaf resolution.

    With ``tolerance_m`` (the clearance spread a node may have), a ridge cell is kept only while it is less
    than ``tolerance_m`` clearer than the clearest passage middle near it: a node on a clearer ridge cell
    keeps at least the passage's clearance anyway. Without that, every gap between furniture makes ridges
    that tripled the floor nodes. Passages whose middle is less than ``min_clearance_m`` clear are closed
    to every actor, so their exact clearance does not matter.

    Returns
    -------
    (nx, ny) bool
    """
    reach = count_cells(below_m, cell_m)
    centre = clearance_m(free, cell_m=cell_m)
    middles = passage_middles(
        free, max_width_cells=2 * reach, clearance_cells=length_in_cells(centre, cell_m)
    )
    middles &= centre >= min_clearance_m - 1e-6
    if not middles.any():
        return middles
    approach = ridge_cells(centre, tolerance_m=0.2 * cell_m) & (centre < below_m)
    near = ndimage.maximum_filter(np.where(middles, centre, 0.0), size=2 * reach + 1)
    if tolerance_m is not None:
        approach &= centre < near + tolerance_m
    lines = middles | (approach & (near > 0))
    # a ridge leads into a passage only when it reaches one; bumps on a ragged wall make short ridges too
    labels, _ = ndimage.label(lines, structure=np.ones((3, 3), bool))
    reaches = np.zeros(labels.max() + 1, bool)
    reaches[labels[middles]] = True
    reaches[0] = False
    return reaches[labels]


def _overlap(a: Layer, b: Layer) -> tuple[tuple[slice, slice], tuple[slice, slice]] | None:
    """Slices of ``a``'s and ``b``'s windows over their common cells, or None when they do not overlap."""
    slices_a, slices_b = [], []
    for axis in (0, 1):
        lo = max(a.origin_cell[axis], b.origin_cell[axis])
        hi = min(a.origin_cell[axis] + a.shape[axis], b.origin_cell[axis] + b.shape[axis])
        if hi <= lo:
            return None
        slices_a.append(slice(lo - a.origin_cell[axis], hi - a.origin_cell[axis]))
        slices_b.append(slice(lo - b.origin_cell[axis], hi - b.origin_cell[axis]))
    return (slices_a[0], slices_a[1]), (slices_b[0], slices_b[1])


def body_free(layer: Layer, *, body_top_m: float) -> np.ndarray:
    """(nx, ny) bool, cells of the layer a body of ``body_top_m`` stands on without touching anything."""
    return layer.own & layer.supported & (layer.headroom_m >= body_top_m)


def layer_clearances(
    layers: Sequence[Layer],
    standable: Sequence[np.ndarray],
    joinable: Sequence[np.ndarray],
    *,
    cell_m: float,
    body_top_m: float,
    join_height_m: float,
    passage_below_m: float,
    tolerance_m: float | None = None,
    min_clearance_m: float = 0.0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Clearance raster and passage middles of every layer, with the free cells of the layers it meets.

    Parameters
    ----------
    layers : sequence of Layer
    standable : sequence of (nx, ny) bool
        Per layer, the cells that get nodes.
    joinable : sequence of (nx, ny) bool
        Per layer, where another layer's free cells may count as open space (floors: everywhere; a flight:
        beyond its run ends only).
    cell_m : float
        Leaf size [m].
    body_top_m, join_height_m : float
        See :class:`app.config.GraphConfig`.
    passage_below_m : float
        Passages at least twice this wide are not reported.
    tolerance_m : float, optional
        See :func:`narrow_lines`.
    min_clearance_m : float
        See :func:`narrow_lines`.

    Returns
    -------
    list of ((nx, ny) float32, (nx, ny) bool)
        Clearance to the nearest obstacle face [m], 0 where not ``standable``; and the standable middle cells
        of passages (:func:`passage_middles`).
    """
    free = [body_free(layer, body_top_m=body_top_m) for layer in layers]
    out = []
    for a, layer in enumerate(layers):
        mask = free[a].copy()
        for b, other in enumerate(layers):
            if b == a or layer.kind == other.kind == NODE_FLOOR or not free[b].any():
                continue  # two floors never meet within a step (storeys are metres apart)
            both = _overlap(layer, other)
            if both is None:
                continue
            sa, sb = both
            near = np.abs(other.surface_z_m[sb] - layer.ref_z_m[sa]) <= join_height_m
            mask[sa] |= joinable[a][sa] & free[b][sb] & near
        clearance = clearance_m(mask, cell_m=cell_m, obstacle_offset=layer.obstacle_offset)
        out.append(
            (
                np.where(standable[a], clearance, 0.0).astype(np.float32),
                narrow_lines(
                    mask,
                    cell_m=cell_m,
                    below_m=passage_below_m,
                    tolerance_m=tolerance_m,
                    min_clearance_m=min_clearance_m,
                )
                & standable[a],
            )
        )
    return out

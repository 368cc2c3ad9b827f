"""Holes in a scanned floor that are floor all the same: the space above them seen free, or one leaf of stray
points amid open floor (:func:`app.graph.walkable.measure_layer` applies both to storey floors)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class HoleRule:
    """How :func:`seen_free_holes` closes a floor's holes."""

    min_headroom_m: float
    """Free height above a hole needed to count it as floor [m]."""
    slab_thickness_m: float
    """A slab underside this far below the floor (or less) shows that the hole lies on a slab [m]."""
    window_cells: int
    """Odd side of the window whose surface share must reach ``min_share`` [cells]."""
    min_share: float
    """Share of the window's cells with floor leaves [-]."""
    span_cells: int = 0
    """Widest hole closed where floor leaves bound it on both sides along x or along y [cells]."""


def seen_free_holes(
    has_surface: np.ndarray,
    supported: np.ndarray,
    free_above: np.ndarray,
    roofed: np.ndarray,
    slab_below: np.ndarray,
    seen_below: np.ndarray,
    *,
    window_cells: int,
    min_share: float,
    span_cells: int = 0,
) -> np.ndarray:
    """Cells of a floor's holes to count as floor: the space above is seen free, under a roof, no void below.

    A sparse scan grazes a floor far from the scanner's path: at a coarse leaf a third of its cells may hold
    a point, too few for the support window of :func:`tolerate_holes`. A cell without a floor leaf is taken as
    floor where (1) nothing occupies its column from the body's lowest height up to the headroom needed
    (``free_above``: a wall, a cupboard or a table is never bridged), (2) something lies above it at all
    in its column or on both sides of it within the window (``roofed``, its gaps closed: inside the building,
    not the unscanned ground beside it; a roof scanned from far below is sparse too), (3) no void lies under
    it: either a slab underside is seen within the slab's thickness below it or in a neighbouring column
    (``slab_below``), or nothing is seen below at all (a ground floor); a column that sees a surface far
    below and no slab is a stairwell or an atrium's edge, and (4) at least ``min_share`` of the
    ``window_cells`` window holds floor leaves, or floor leaves bound the hole on both sides along x or along
    y at most ``span_cells`` apart (:func:`bounded_gaps`: the strip between two sweeps of a hand-held
    scanner's beam across a floor far from its path, however few points the sweeps hold), so the hole lies
    within this floor's scanned surface, not beside it (a dais layer stays off the hall floor around it).

    Parameters
    ----------
    has_surface, supported, free_above, roofed, slab_below, seen_below : (nx, ny) bool
    window_cells : int
        Odd window side [cells].
    min_share : float
        Required share of surface cells in the window.
    span_cells : int
        Widest hole bounded by surface cells on two opposite sides that is closed [cells]; 0: none.

    Returns
    -------
    (nx, ny) bool
        ``supported`` with the holes that pass added.

    Examples
    --------
    >>> floor = np.zeros((7, 7), bool); floor[::2, ::2] = True     # a quarter of the cells scanned
    >>> ones = np.ones((7, 7), bool)
    >>> filled = seen_free_holes(floor, floor, ones, ones, ~ones, ~ones, window_cells=5, min_share=0.15)
    >>> bool(filled[3, 3]), bool(seen_free_holes(floor, floor, ones, ones, ~ones, ones, window_cells=5,
    ...                                           min_share=0.15)[3, 3])
    (True, False)
    """
    share = ndimage.uniform_filter(has_surface.astype(np.float32), size=window_cells, mode="constant")
    slab_near = ndimage.maximum_filter(slab_below, size=3, mode="constant")
    # a sparse roof's gaps closed, never grown past its edge: a cell beside the building sees the roof in
    # its window too, on one side only
    pad = window_cells
    roofed = roofed | square_closing(np.pad(roofed, pad), window_cells)[pad:-pad, pad:-pad]
    no_void = slab_near | ~seen_below
    within = (share >= min_share - 1e-6) | bounded_gaps(has_surface, span_cells)
    return supported | (free_above & roofed & no_void & within)


def square_closing(image: np.ndarray, side: int) -> np.ndarray:
    """``ndimage.binary_closing(image, np.ones((side, side)))`` (outside the image counts as empty).

    A square is the product of two segments, so the dilation and the erosion each run as one 1D maximum
    (minimum) filter per axis, whose cost does not grow with ``side``; an even side, whose 2D window scipy
    places differently, goes to ``binary_closing`` itself.

    Parameters
    ----------
    image : (nx, ny) bool array
    side : int
        Side of the square [cells].

    Returns
    -------
    (nx, ny) bool array

    Examples
    --------
    >>> image = np.zeros((5, 7), bool); image[2, [1, 3, 5]] = True
    >>> square_closing(image, 3).astype(int)[2].tolist()
    [0, 1, 1, 1, 1, 1, 0]
    """
    if side % 2 == 0:
        return ndimage.binary_closing(image, np.ones((side, side), bool))
    grown = image.astype(np.uint8)
    for axis in (0, 1):
        grown = ndimage.maximum_filter1d(grown, side, axis=axis, mode="constant", cval=0)
    for axis in (0, 1):
        grown = ndimage.minimum_filter1d(grown, side, axis=axis, mode="constant", cval=0)
    return grown.astype(bool)


def bounded_gaps(surface: np.ndarray, span_cells: int) -> np.ndarray:
    """Cells without surface that lie between surface cells at most ``span_cells + 1`` apart along x or y.

    Examples
    --------
    >>> row = np.array([[1, 0, 0, 1, 0, 0, 0, 0, 1, 0]], bool)
    >>> bounded_gaps(row, 3).astype(int).tolist()
    [[0, 1, 1, 0, 0, 0, 0, 0, 0, 0]]
    """
    gaps = np.zeros(surface.shape, dtype=bool)
    if span_cells <= 0:
        return gaps
    for axis in (0, 1):
        last, following = nearest_along(surface, axis)
        bounded = (last >= 0) & (following < surface.shape[axis])
        gaps |= ~surface & bounded & (following - last <= span_cells + 1)
    return gaps


def nearest_along(marks: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Index along ``axis`` of the nearest marked cell at or before each cell and at or after it (-1 and
    the axis length where there is none).

    Examples
    --------
    >>> last, following = nearest_along(np.array([[0, 1, 0, 0, 1]], bool), 1)
    >>> last.tolist(), following.tolist()
    ([[-1, 1, 1, 1, 4]], [[1, 1, 4, 4, 4]])
    """
    n = marks.shape[axis]
    index = np.broadcast_to(np.arange(n).reshape((-1, 1) if axis == 0 else (1, -1)), marks.shape)
    last = np.maximum.accumulate(np.where(marks, index, -1), axis=axis)
    following = np.flip(np.minimum.accumulate(np.flip(np.where(marks, index, n), axis=axis), axis=axis),
                        axis=axis)
    return last, following


def drop_specks(
    headroom_m: np.ndarray, supported: np.ndarray, min_headroom_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Single cells that block a floor amid open floor, taken as open floor with their neighbours' headroom.

    A cell with less than ``min_headroom_m`` (or no support) whose eight neighbours are all supported with
    at least that much is one leaf of stray points in the open (a mixed pixel between a wall and the room
    behind, a ghost of a moving person): no piece of furniture or building stands on a single leaf with
    free floor all round it at the leaf sizes octonav uses (5-16 cm).

    Returns
    -------
    headroom_m : (nx, ny) float32
        The specks get the least headroom of their neighbours.
    supported : (nx, ny) bool
        The specks are supported.

    Examples
    --------
    >>> head = np.full((5, 5), 2.5, np.float32); head[2, 2] = 0.3
    >>> h, s = drop_specks(head, np.ones((5, 5), bool), 1.0)
    >>> float(h[2, 2]), bool(s[2, 2])
    (2.5, True)
    """
    open_floor = supported & (headroom_m >= min_headroom_m)
    neighbours = ndimage.uniform_filter(open_floor.astype(np.float32), size=3, mode="constant") * 9
    speck = ~open_floor & (neighbours >= 8 - 1e-4)
    if not speck.any():
        return headroom_m, supported
    least = ndimage.minimum_filter(np.where(open_floor, headroom_m, np.inf), size=3, mode="constant")
    return (np.where(speck, least, headroom_m).astype(np.float32), supported | speck)

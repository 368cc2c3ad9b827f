"""Which xy columns of a storey are wall: full height and reaching the ceiling, lintels over openings, and
thin objects fixed to a wall (the column half of :mod:`app.enrich.walls`).

Columns are images over the storey's xy cells, in cells from the grid corner. A column is full height when
its leaves span the local clear height (floor to ceiling above it), judged with its 8 neighbours; its own
cover is judged without them. Nothing here assumes a wall direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.config import WallConfig
from app.frame import OctreeFrame
from app.protocols import StoreyLike

GAP_CELLS = 2  # a sparse scan leaves at most this many cells of a floor or ceiling empty in a row
CONTACT_FILL = 0.5  # sparse scans leave a third of 5 cm cells empty, so half the band under the ceiling


@dataclass(frozen=True)
class WallGrid:
    """The xy grid over a building's full leaves that the wall stages work on, and its slab leaves."""

    lo: np.ndarray
    """(3,) int64 deepest-level cell of the grid's corner; its k is 0 (rows keep the octree's numbers)."""
    shape: tuple[int, int]
    """Columns of the grid along x and y."""
    k_top: int
    """Highest occupied cell row."""
    slab_leaves: np.ndarray
    """(q,) int64 indices of the leaves not available to the wall stages (floor, ceiling, transient)."""
    slab_k: np.ndarray
    """(q,) cell row of each of ``slab_leaves``."""

    @classmethod
    def of(cls, ijk: np.ndarray, available: np.ndarray) -> WallGrid:
        """The grid of the (n, 3) int32 cells ``ijk`` (n >= 1) with ``available`` (n,) bool leaves."""
        # per axis: numpy's axis-0 reduction of an (n, 3) int32 array is an order of magnitude slower
        lo = np.array([ijk[:, 0].min(), ijk[:, 1].min(), 0], dtype=np.int64)
        shape = (int(ijk[:, 0].max() - lo[0]) + 1, int(ijk[:, 1].max() - lo[1]) + 1)
        slab_leaves = np.flatnonzero(~available)
        return cls(lo, shape, int(ijk[:, 2].max()), slab_leaves, ijk[slab_leaves, 2])

    def cells(self, ijk: np.ndarray, leaves: np.ndarray) -> np.ndarray:
        """(m, 3) int64 cells of ``leaves`` counted from the grid's corner."""
        return ijk.take(leaves, axis=0).astype(np.int64) - self.lo


@dataclass(frozen=True)
class StoreyRows:
    """The cell rows of one storey: its floor, the next storey's floor and its clear height."""

    k_floor: int
    """Row holding the storey's floor."""
    k_next: int
    """Row holding the floor of the storey above (one above the top row when there is none)."""
    height_cells: int
    """Floor-to-ceiling height in whole cells (>= 1)."""

    @classmethod
    def of(cls, storey: StoreyLike, above: StoreyLike | None, frame: OctreeFrame, k_top: int) -> StoreyRows:
        k_floor = frame.row_of(storey.floor_z_m)
        k_next = frame.row_of(above.floor_z_m) if above else k_top + 1
        return cls(k_floor, k_next, frame.cells(storey.ceiling_z_m - storey.floor_z_m, minimum=1))

    def slab(self, grid: WallGrid, ijk: np.ndarray) -> np.ndarray:
        """(q, 3) int64 grid cells of the storey's floor, dropped ceilings and slab underside: the slab leaves
        from a row under its floor up to the next storey's floor."""
        in_storey = grid.slab_leaves[(grid.slab_k >= self.k_floor - 1) & (grid.slab_k < self.k_next)]
        return grid.cells(ijk, in_storey)


def real_storeys(storeys: tuple[StoreyLike, ...]) -> list[tuple[StoreyLike, StoreyLike | None]]:
    """The storeys that are no landing, lowest first, each with the one above it (None for the top)."""
    real = sorted((s for s in storeys if not s.landing), key=lambda s: s.floor_z_m)
    return list(zip(real, [*real[1:], None], strict=False))  # not strict: no storey, no None beside it


@dataclass(frozen=True)
class Cover:
    """Per-column images of one storey's cover (see :func:`column_cover`)."""

    full: np.ndarray
    reaches: np.ndarray
    tall: np.ndarray
    own: np.ndarray
    ceiling: np.ndarray
    """(shape) int64 cell row of the ceiling above each column (the first row above its clear height)."""


def column_cover(local: np.ndarray, slab: np.ndarray, shape: tuple[int, int], rows: StoreyRows, *,
                 frame: OctreeFrame, cfg: WallConfig) -> Cover:
    """Full-height columns of one storey, columns whose leaves reach the ceiling, and each column's own cover.

    ``local`` (p, 3) are the storey's candidate leaves and ``slab`` (q, 3) its floor and ceiling leaves, in
    cells from the grid corner; ``rows`` are the storey's floor row and clear height. The clear height of a
    column runs from the floor to the ceiling above it (see :func:`_surface_height` for columns under a wall);
    a dropped ceiling lowers it. A column is judged together with its 8 neighbours, which absorb a noisy face
    spread over two columns and the empty cells of a sparse scan.

    Returns
    -------
    Cover
        With these (shape) images:

    full : (shape) bool
        The leaves cover ``min_height_fraction`` of the clear height and touch the ceiling.
    reaches : (shape) bool
        The column has a leaf in the ``ceiling_contact_m`` under the ceiling and, with its neighbours, fills
        half of that band (touches the ceiling). A 2 m locker under a 2.2 m dropped ceiling does not; nor do
        stray leaves just under the ceiling.
    tall : (shape) bool
        The leaves cover ``min_height_fraction`` of the clear height, touching the ceiling or not.
    own : (shape) float64
        Share of the clear height covered by the column's own leaves, without its neighbours (0 .. 1). A wall
        face crosses every column it passes through over its whole height, at any orientation; the column
        beside a door jamb or in front of a wall borrows only its neighbours' cover.
    """
    if len(local) == 0:
        none = np.zeros(shape, bool)
        return Cover(none, none, none, np.zeros(shape), np.zeros(shape, np.int64))
    k_floor, height_cells = rows.k_floor, rows.height_cells
    reach = frame.cells(cfg.max_wall_thickness_m) // 2 + 2
    is_low = slab[:, 2] <= k_floor + height_cells // 2
    floor = _surface_height(shape, slab[is_low, :2], slab[is_low, 2], False, k_floor, reach)
    ceiling = _surface_height(shape, slab[~is_low, :2], slab[~is_low, 2], True, floor + height_cells + 1,
                              reach)
    low, high = floor[local[:, 0], local[:, 1]], ceiling[local[:, 0], local[:, 1]]
    inside = (local[:, 2] > low) & (local[:, 2] < high)  # not the slab edges of a stairwell, say
    k = local[inside, 2] - int(floor.min())
    covered = _neighbourhood_count(local[inside, 0], local[inside, 1], k, shape, int(k.max(initial=0)) + 1)
    alone = _neighbourhood_count(local[inside, 0], local[inside, 1], k, shape, int(k.max(initial=0)) + 1,
                                 radius=0)
    contact_cells = frame.cells(cfg.ceiling_contact_m, minimum=1)
    depth = high - local[:, 2] - 1  # 0 = right under the ceiling
    near = (depth >= 0) & (depth < contact_cells)
    # a wider neighbourhood here: the band is only a few cells high, and sparse scans leave it patchy
    i, j = local[near, 0], local[near, 1]
    contact = _neighbourhood_count(i, j, depth[near], shape, contact_cells, radius=2)
    own = np.bincount(i * shape[1] + j, minlength=shape[0] * shape[1]).reshape(shape)
    # ... but the column or one of its 8 neighbours must touch the ceiling itself: the side panel of a
    # locker two cells from a wall borrows the wall's contact otherwise (under a dropped ceiling a 2 m locker
    # is also full height)
    self_contact = ndimage.binary_dilation(own > 0, np.ones((3, 3), bool))
    touches = (contact >= CONTACT_FILL * contact_cells) & self_contact
    clear = np.maximum(ceiling - floor - 1, 1)
    tall = covered >= cfg.min_height_fraction * clear
    return Cover(touches & tall, touches & (own > 0), tall, np.minimum(alone / clear, 1.0), ceiling)


def _neighbourhood_count(i: np.ndarray, j: np.ndarray, k: np.ndarray, shape: tuple[int, int], k_size: int,
                         radius: int = 1) -> np.ndarray:
    """(shape) int64: distinct heights ``k`` (0 .. k_size-1) among the leaves of the columns within ``radius``
    (Chebyshev) of each column.

    Heights are bits of one packed byte column per (i, j), so the union over neighbours is a bitwise or.
    """
    n_bytes = k_size // 8 + 1
    # cells are unique, so no two leaves set the same bit and a sum of bit values is their bitwise or
    packed = np.bincount((i * shape[1] + j) * n_bytes + (k >> 3), weights=np.left_shift(1, k & 7),
                         minlength=shape[0] * shape[1] * n_bytes).astype(np.uint8).reshape(shape + (n_bytes,))
    padded = np.pad(packed, ((radius, radius), (radius, radius), (0, 0)))
    union = np.zeros_like(packed)
    for di in range(2 * radius + 1):
        for dj in range(2 * radius + 1):
            union |= padded[di:di + shape[0], dj:dj + shape[1]]
    return np.bitwise_count(union).sum(axis=2, dtype=np.int64)


def _surface_height(shape: tuple[int, int], ij: np.ndarray, k: np.ndarray, lowest: bool,
                    default: np.ndarray | int, reach_cells: int) -> np.ndarray:
    """(shape) int64: lowest (or highest) ``k`` per column; a column without leaves takes the lowest (highest)
    value within ``reach_cells``, then ``default``.

    Wall columns have no floor or ceiling leaves of their own; their room's surface lies within a few cells.
    Of two rooms at different heights the lower ceiling (higher floor) is the cautious one for both faces.
    The gaps of a sparse scan inside a room are filled from within ``GAP_CELLS`` first, so that a column
    next to a wall keeps its own room's ceiling rather than the dropped ceiling of the room behind the wall
    (under which a locker against the wall would reach the ceiling).
    """
    sentinel = 2**30 if lowest else -(2**30)  # scipy's extreme filters mangle the int64 extremes
    image = np.full(shape, sentinel, dtype=np.int64)
    (np.minimum if lowest else np.maximum).at(image, (ij[:, 0], ij[:, 1]), k)
    extreme = ndimage.minimum_filter if lowest else ndimage.maximum_filter
    for cells in (min(GAP_CELLS, reach_cells), reach_cells):
        image = np.where(image == sentinel, extreme(image, size=2 * cells + 1), image)
    return np.where(image == sentinel, default, image)


def wall_columns(cover: Cover, occupied: np.ndarray, *, frame: OctreeFrame, cfg: WallConfig
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Wall columns of one storey and the lintel columns beside them, at any wall orientation.

    Parameters
    ----------
    cover : Cover
        The storey's column cover from :func:`column_cover`.
    occupied : (shape) bool
        The column holds a leaf still to classify.
    frame : OctreeFrame
        The octree's frame (leaf size).
    cfg : WallConfig

    Returns
    -------
    columns : (shape) bool
        Occupied and full height with their neighbours (see :func:`column_cover`); plus, between such
        columns, columns within ``max_hidden_top_m`` whose own leaves cover ``min_column_cover`` of the clear
        height and that are tall with their neighbours but miss the ceiling (the top hidden behind a stair
        flight).
    lintel : (shape) bool
        Not wall columns, their own leaves reaching the ceiling, within ``max_opening_m`` / 2 of a wall
        column: the wall over a door or window (only the leaves hanging from the ceiling are wall there,
        see :func:`hanging_run`).
    """
    own_ok = cover.own >= cfg.min_column_cover
    core = cover.full & cover.reaches
    # the radius of a disk whose diameter spans the gap
    hidden = _closing(core, frame.cells(cfg.max_hidden_top_m / 2)) & own_ok & cover.tall
    columns = core | hidden
    near = _dilation(columns, frame.cells(cfg.max_opening_m / 2))
    return columns, near & cover.reaches & ~columns


def _disk(radius: int) -> np.ndarray:
    d = np.arange(-radius, radius + 1)
    return d[:, None] ** 2 + d[None, :] ** 2 <= radius * radius + radius  # a rounder disk than r^2


def _dilation(image: np.ndarray, radius: int) -> np.ndarray:
    if radius <= 0:
        return image.copy()
    return ndimage.binary_dilation(image, _disk(radius))


def _closing(image: np.ndarray, radius: int) -> np.ndarray:
    """Binary closing by a disk, with the image padded so that nothing at its border erodes away."""
    if radius <= 0:
        return image.copy()
    padded = np.pad(image, radius + 1)
    closed = ndimage.binary_closing(padded, _disk(radius))
    return closed[radius + 1:-radius - 1, radius + 1:-radius - 1]


def hanging_run(cells: np.ndarray, ceiling: np.ndarray, max_gap_cells: int = 1) -> np.ndarray:
    """(p,) bool: the leaves that hang from the ceiling of their column in an unbroken run.

    ``cells`` (p, 3) are leaves in non-negative cells, ``ceiling`` (shape) the first cell row above each
    column's clear height. Going down a column from the ceiling, a leaf belongs to the run while at most
    ``max_gap_cells`` rows above it (in total) are empty; the lintel over a door, not the leaf or doorstop
    under it.

    Examples
    --------
    >>> cells = np.array([[0, 0, 9], [0, 0, 8], [0, 0, 6], [0, 0, 2], [1, 0, 5]])
    >>> hanging_run(cells, np.full((2, 1), 10)).tolist()
    [True, True, True, False, False]
    """
    run = np.zeros(len(cells), dtype=bool)
    if len(cells) == 0:
        return run
    depth = ceiling[cells[:, 0], cells[:, 1]] - cells[:, 2] - 1  # 0 = right under the ceiling
    inside = np.flatnonzero(depth >= 0)
    column = cells[inside, 0] * ceiling.shape[1] + cells[inside, 1]
    order = np.lexsort((depth[inside], column))
    column, d = column[order], depth[inside][order]
    first = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    rank = np.arange(len(column)) - np.repeat(first, np.diff(np.r_[first, len(column)]))
    run[inside[order]] = d - rank <= max_gap_cells
    return run


def beside_wall(cells: np.ndarray, in_wall: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """(p,) bool: leaves outside wall columns, in a column next to one, with a wall leaf at their height.

    ``cells`` (p, 3) are a storey's leaves in non-negative cells, ``in_wall`` (p,) those already wall,
    ``columns`` (shape) the wall columns. A face that noise, or its angle to the grid, spreads over two
    columns leaves the second one thin; its leaves lie beside the first column's at the same heights.
    Furniture against a wall hides the wall at its own heights, so beside its leaves the wall column is
    empty (only a top that reaches into the wall's column has wall leaves beside it).

    Examples
    --------
    >>> cells = np.array([[0, 0, k] for k in range(6)] + [[1, 0, 2], [1, 0, 5], [1, 0, 9]])
    >>> columns = np.zeros((3, 1), bool); columns[0, 0] = True
    >>> beside_wall(cells, np.arange(9) < 4, columns).tolist()
    [False, False, False, False, False, False, True, False, False]
    """
    out = np.zeros(len(cells), dtype=bool)
    near = _dilation(columns, 1) & ~columns
    candidate = np.flatnonzero(near[cells[:, 0], cells[:, 1]])
    if len(candidate) == 0 or not in_wall.any():
        return out
    wall = cells[in_wall]
    k0 = int(min(wall[:, 2].min(), cells[candidate, 2].min())) - 1
    image = np.zeros((*columns.shape, int(max(wall[:, 2].max(), cells[candidate, 2].max())) - k0 + 2), bool)
    image[wall[:, 0], wall[:, 1], wall[:, 2] - k0] = True
    # face neighbours at the same height: a cupboard's side edge touches the wall only diagonally (the
    # dilation by that cross, as four shifted copies)
    grown = image.copy()
    grown[1:] |= image[:-1]
    grown[:-1] |= image[1:]
    grown[:, 1:] |= image[:, :-1]
    grown[:, :-1] |= image[:, 1:]
    c = cells[candidate]
    out[candidate] = grown[c[:, 0], c[:, 1], c[:, 2] - k0]
    return out


def thin_attachments(wall: np.ndarray, other: np.ndarray, axis: int) -> np.ndarray:
    """(p,) bool: leaves of wall columns that belong to a thin object fixed to the wall's face.

    ``wall`` (p, 3) are the leaves of the columns of walls across ``axis`` (0: walls x = const), ``other``
    (q, 3) the storey's leaves outside wall columns, both in non-negative cells. A handrail or a balustrade
    mounted flush on a wall is about one leaf deep: its room side lies in the next column, where nothing lies
    behind it (one more leaf into the room), and it runs on along the wall or up to the next post (it has
    another leaf of its own). Where it crosses the wall's
    column it hides the wall, so the wall-column leaf beside such a room-side leaf is the object's, not the
    wall's. A cupboard or a table top touching a wall goes deeper into the room and is not thin; a stray
    noisy leaf beside a face has no neighbour of its own.

    Examples
    --------
    >>> wall = np.array([[0, 0, k] for k in range(6)])
    >>> rail = np.array([[0, 1, 3], [1, 1, 3], [1, 0, 3]])
    >>> thin_attachments(wall, rail, 1).tolist()
    [False, False, False, True, False, False]
    """
    attached = np.zeros(len(wall), dtype=bool)
    if len(wall) == 0 or len(other) == 0:
        return attached
    # padded by one cell on every side so that neighbour keys never wrap
    size = np.maximum(wall.max(axis=0), other.max(axis=0)) + 3
    # only columns next to a wall column across ``axis`` can hold an attachment: keep the leaves within two
    # columns of those, so the key sets stay small
    wall_image, other_image = np.zeros((2, size[0], size[1]), dtype=bool)
    wall_image[wall[:, 0] + 1, wall[:, 1] + 1] = True
    other_image[other[:, 0] + 1, other[:, 1] + 1] = True
    beside_wall = other_image & (np.roll(wall_image, 1, axis=axis) | np.roll(wall_image, -1, axis=axis))
    zone = ndimage.binary_dilation(beside_wall, np.ones((5, 5), bool))
    wall_in, other_in = zone[wall[:, 0] + 1, wall[:, 1] + 1], zone[other[:, 0] + 1, other[:, 1] + 1]
    near_wall, near_other = wall[wall_in], other[other_in]
    if len(near_wall) == 0 or len(near_other) == 0:
        return attached

    def key(c: np.ndarray) -> np.ndarray:
        return ((c[:, 0] + 1) * size[1] + c[:, 1] + 1) * size[2] + c[:, 2] + 1

    def present(c: np.ndarray, keys: np.ndarray) -> np.ndarray:
        k = key(c)
        return keys[np.minimum(np.searchsorted(keys, k), len(keys) - 1)] == k

    # sorted by key, the shifted queries come sorted too, which searchsorted answers much faster
    other_keys = key(near_other)
    order_other, order_wall = np.argsort(other_keys), np.argsort(key(near_wall))
    near_other, other_keys = near_other[order_other], other_keys[order_other]
    near_wall = near_wall[order_wall]
    all_keys = np.sort(np.concatenate([other_keys, key(near_wall)]))
    steps = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    own_neighbours = sum(present(near_other + d, other_keys).astype(np.int8) for d in steps)
    linked_keys = np.sort(key(near_other[own_neighbours >= 1]))
    if len(linked_keys) == 0:
        return attached
    found = np.zeros(len(near_wall), dtype=bool)
    for d in steps[2 * axis:2 * axis + 2]:
        beside = near_wall + d
        found |= present(beside, linked_keys) & ~present(beside + d, all_keys)
    attached[np.flatnonzero(wall_in)[order_wall]] = found
    return attached

"""Standable cells and their headroom, per layer, from columns of full leaves (thesis 3.3.1 "checking space
vertically", vectorised at leaf resolution).

A *layer* is one walking surface seen from above on a leaf-size xy raster: a storey floor, a stair flight or
a landing. Per cell:

* the surface: floor or stair leaves within a band around the height the layer expects there (the storey
  floor; a flight's pitch line). Scans have holes, so a cell is *supported* when enough of the columns in a
  small window around it hold surface leaves (a fraction below one half keeps a clean edge where it is);
  on a storey floor, holes whose space above is seen free under a roof and over a slab, and single blocked
  leaves amid open floor, are floor too (:mod:`app.graph.holes`);
* the headroom: from the surface up to the bottom of the lowest occupied leaf above ``body_bottom_m``
  (anything: wall, table top, lintel, the soffit of a flight overhead), capped. This is the same test as the
  thesis's walk over the leaves above a cut leaf, done for all columns at once on the full leaves; empty
  leaves are the complement and need not be visited.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.config import GraphConfig
from app.constants import LeafClass
from app.enrich.columns import VerticalIndex
from app.frame import cell_centres, cell_corners
from app.graph.holes import HoleRule, drop_specks, seen_free_holes
from app.octree.types import FullLeaves, OctreeFrame


@dataclass(frozen=True)
class LeafColumns:
    """The full leaves as seen by the column queries."""

    full: FullLeaves
    is_surface: np.ndarray
    """(n,) bool, floor or stair leaf: something a walker can stand on."""
    frame: OctreeFrame
    vertical: VerticalIndex
    """Single-cell column lookups over the same leaves (what lies above or below a window's cells)."""

    def select(
        self, lo_ij: tuple[int, int], shape: tuple[int, int], z_lo_m: float, z_hi_m: float
    ) -> np.ndarray:
        """Indices of the leaves in the xy window ``lo_ij + [0, shape)`` whose centre lies in ``[z_lo_m,
        z_hi_m]`` (int64; the z test runs first, on the int32 rows, as it discards most leaves)."""
        first, stop = self.frame.rows_centred_in(z_lo_m, z_hi_m)
        ijk = self.full.ijk
        k = ijk[:, 2]
        rows = np.flatnonzero((k >= first) & (k < stop))
        i, j = ijk[rows, 0] - lo_ij[0], ijk[rows, 1] - lo_ij[1]
        return rows[(i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])]

    def centre_z_m(self, idx: np.ndarray) -> np.ndarray:
        """(m,) float64, local-frame z of the leaf centres [m]."""
        return self.frame.centre_z(self.full.ijk[idx, 2])

    def mean_m(self, idx: np.ndarray, axes: slice | int) -> np.ndarray:
        """Local-frame mean of the leaves' point coordinates along ``axes`` [m] (finer than the leaf grid)."""
        counts = np.maximum(self.full.counts[idx], 1)
        sums = self.full.sum_xyz[idx, axes]
        return self.frame.origin[axes] + sums / (counts if sums.ndim == 1 else counts[:, None])


def leaf_columns(frame: OctreeFrame, full: FullLeaves, leaf_class: np.ndarray) -> LeafColumns:
    """Prepare the full leaves and their classes (``LeafClass`` codes, (n,)) for :func:`measure_layer`."""
    is_surface = (leaf_class == LeafClass.FLOOR) | (leaf_class == LeafClass.STAIR)
    return LeafColumns(full=full, is_surface=is_surface, frame=frame, vertical=VerticalIndex(full.ijk))


@dataclass(frozen=True)
class Layer:
    """One walking surface on a leaf-resolution raster window (arrays (nx, ny), indexed [ix, iy])."""

    kind: int
    """``NODE_FLOOR`` or ``NODE_STAIR``."""
    storey: int
    origin_cell: tuple[int, int]
    """Deepest-level (i, j) of window cell [0, 0]."""
    own: np.ndarray
    """bool, cells this layer may place nodes on (a flight: its footprint, not the floors beyond)."""
    ref_z_m: np.ndarray
    """float32, the height the layer expects its surface at (flights: clipped pitch line) [m]."""
    surface_z_m: np.ndarray
    """float32, walking surface [m]."""
    supported: np.ndarray
    """bool, enough surface leaves around the cell to stand on."""
    headroom_m: np.ndarray
    """float32, free height above the surface, capped, with scan gaps in obstacles filled
    (:func:`fill_obstacle_holes`) [m]; 0 where not supported."""
    obstacle_offset: np.ndarray
    """(nx, ny, 2) float32, mean x, y of the points of the leaf that bounds the headroom (where a wall face
    or a table edge lies within its cell), relative to the cell centre [cells]; NaN where nothing bounds
    it."""

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.own.shape[0]), int(self.own.shape[1]))

    def standable(self, min_headroom_m: float) -> np.ndarray:
        """(nx, ny) bool, cells of the layer an actor of ``min_headroom_m`` can stand on."""
        return self.own & self.supported & (self.headroom_m >= min_headroom_m)


def tolerate_holes(
    has_surface: np.ndarray, *, window_cells: int, fraction: float, blocked: np.ndarray | None = None
) -> np.ndarray:
    """Standable support: cells with surface leaves, cells whose ``window_cells`` window holds at least
    ``fraction`` surface columns, and remaining gaps with at least six supported neighbours.

    Columns occupied just above the surface (``blocked``: a wall, a cupboard) say nothing about the scan of
    the floor, which is hidden under them; they are left out of the share. Without that, the floor of a
    door opening (scanned sparsely, through the opening only) is not supported near its jambs, because
    half its window lies under the wall, and a 1.2 m door shrinks to 0.75 m.

    Parameters
    ----------
    has_surface : (nx, ny) bool
    window_cells : int
        Odd window side [cells]; 1 disables the window test.
    fraction : float
        Required share of surface columns among the window's columns that are not ``blocked``; outside the
        raster counts as no surface. Above 4/9, a cell beside a clean edge (four of nine columns of a 9-cell
        window) does not grow the edge.
    blocked : (nx, ny) bool, optional
        Columns occupied just above the surface; none by default.

    Returns
    -------
    (nx, ny) bool

    Examples
    --------
    >>> floor = np.ones((5, 5), bool); floor[2, 2] = False   # a one-cell scan gap
    >>> bool(tolerate_holes(floor, window_cells=3, fraction=0.45)[2, 2])
    True
    """
    supported = has_surface.copy()
    if window_cells > 1:
        counted = np.ones(has_surface.shape, bool) if blocked is None else ~blocked | has_surface
        hits = ndimage.uniform_filter(
            (has_surface & counted).astype(np.float32), size=window_cells, mode="constant"
        )
        total = ndimage.uniform_filter(counted.astype(np.float32), size=window_cells, mode="constant")
        supported |= hits >= (fraction - 1e-6) * np.maximum(total, 1e-6)
    neighbours = ndimage.uniform_filter(supported.astype(np.float32), size=3, mode="constant") * 9
    return supported | (neighbours >= 6 - 1e-4)


def fill_obstacle_holes(headroom_m: np.ndarray) -> np.ndarray:
    """Headroom lowered to the third highest of each 3 x 3 neighbourhood where that is lower.

    A sparse scan leaves leaf-size gaps in a table top or a lintel; a column with seven or more lower
    neighbours is such a gap. Edges stay where they are: a cell beside a wall, a door jamb or in a room
    corner has at most five lower neighbours.

    Examples
    --------
    >>> table = np.full((5, 5), 0.7, np.float32); table[2, 2] = 2.5   # a scan gap in a table top
    >>> round(float(fill_obstacle_holes(table)[2, 2]), 2)
    0.7
    """
    third_highest = ndimage.rank_filter(headroom_m, rank=-3, size=3, mode="nearest")
    return np.minimum(headroom_m, third_highest).astype(np.float32)


def drop_pockets(standable: np.ndarray, *, min_cells: int) -> np.ndarray:
    """``standable`` without its 4-connected regions of fewer than ``min_cells`` cells (scan gaps under
    furniture, islands no actor fits on).

    Examples
    --------
    >>> cells = np.zeros((6, 6), bool); cells[:, :3] = True; cells[4, 5] = True
    >>> int(drop_pockets(cells, min_cells=4).sum())
    18
    """
    labels, _ = ndimage.label(standable)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return sizes[labels] >= min_cells


def _close_seen_free(
    columns: LeafColumns,
    window: _WindowLeaves,
    supported: np.ndarray,
    surface: _Surface,
    headroom_m: np.ndarray,
    rule: HoleRule,
    band_m: float,
) -> np.ndarray:
    """:func:`seen_free_holes` with the columns above and below a flat layer looked up in the leaves'
    column index."""
    nx, ny = window.shape
    floor_z = float(surface.z_m.reshape(-1)[0])
    frame, vertical = columns.frame, columns.vertical
    top = float(cell_corners(2**frame.depth + 1, frame.origin[2], frame.leaf_size_m))
    column_window = vertical.window_columns(window.origin_cell, (nx, ny))
    roof_row = frame.rows_centred_in(floor_z + rule.min_headroom_m, top)[0]
    roofed = vertical.any_from_row(column_window, roof_row)
    first, stop = frame.rows_centred_in(frame.origin[2] - frame.leaf_size_m, floor_z - band_m - 1e-6)
    # rows grow with height: the highest leaf below the floor's band tells whether any lies within a slab
    highest = vertical.highest_below_row(column_window, stop)
    seen_below = (highest >= 0) & (highest >= first)
    slab = seen_below & (frame.centre_z(highest) >= floor_z - rule.slab_thickness_m)
    return seen_free_holes(
        surface.has_surface, supported, headroom_m >= rule.min_headroom_m, roofed.reshape(nx, ny),
        slab.reshape(nx, ny), seen_below.reshape(nx, ny), window_cells=rule.window_cells,
        min_share=rule.min_share, span_cells=rule.span_cells,
    )


def _fill_from_nearest(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``values`` with every unknown cell taken from the nearest known one (unchanged if none is known)."""
    if known.all() or not known.any():
        return values
    _, (ix, iy) = ndimage.distance_transform_edt(~known, return_indices=True)
    return values[ix, iy]


@dataclass(frozen=True)
class ColumnRule:
    """How :func:`measure_layer` reads a layer's columns: the body's extent, the support window, the
    headroom below which a column counts as blocked (every layer of one graph shares it)."""

    body_bottom_m: float
    """Occupancy lower than this above the surface is ignored [m]."""
    headroom_cap_m: float
    """Headroom is capped here [m]."""
    support_window_cells: int
    """See :func:`tolerate_holes` [cells]."""
    support_fraction: float
    """See :func:`tolerate_holes` [-]."""
    blocked_below_m: float
    """Columns with less headroom than this are ``blocked`` for :func:`tolerate_holes` [m]."""

    @classmethod
    def from_config(cls, cfg: GraphConfig, frame: OctreeFrame) -> ColumnRule:
        """The rule of ``cfg`` at ``frame``'s leaf size."""
        return cls(
            body_bottom_m=cfg.body_bottom_m,
            headroom_cap_m=cfg.headroom_cap_m,
            support_window_cells=frame.window_cells(cfg.support_window_m),
            support_fraction=cfg.support_fraction,
            blocked_below_m=cfg.min_headroom_m,
        )


def measure_layer(
    columns: LeafColumns,
    *,
    kind: int,
    storey: int,
    origin_cell: tuple[int, int],
    own: np.ndarray,
    ref_z_m: np.ndarray,
    band_m: float,
    flat: bool,
    rule: ColumnRule,
    known_surface: np.ndarray | None = None,
    holes: HoleRule | None = None,
) -> Layer:
    """Surface, support and headroom of every cell of one layer's window.

    The leaves of the window's columns near the layer give its surface (:func:`_surface`) and the headroom
    above it (:func:`_headroom`); the cells with enough surface around are supported (:func:`_supported`),
    and the headroom of the others is 0.

    Parameters
    ----------
    columns : LeafColumns
    kind, storey : int
        Copied into the layer.
    origin_cell : (int, int)
        Deepest-level (i, j) of window cell [0, 0].
    own : (nx, ny) bool
        Cells the layer may place nodes on.
    ref_z_m : (nx, ny) float
        Expected surface height; surface leaves count when their centre is within ``band_m`` of it.
    band_m : float
        Half-height of the surface band [m].
    flat : bool
        The surface is ``ref_z_m`` itself (storey floors); otherwise the leaves' heights (stairs, see
        :func:`_surface`). Support always needs floor or stair leaves.
    rule : ColumnRule
        The body's extent, the support window and the headroom of a blocked column.
    known_surface : (nx, ny) bool, optional
        Cells known to be walking surface whatever the scan density (a stair footprint measured by the stair
        stage): supported even where sparse points leave a hole.
    holes : HoleRule, optional
        Close the floor's holes whose space above is seen free (:func:`seen_free_holes`) and drop its
        specks (:func:`drop_specks`); flat layers only.

    Returns
    -------
    Layer
    """
    ref = np.asarray(ref_z_m, dtype=np.float32)
    window = _window_leaves(columns, origin_cell, ref, band_m=band_m, reach_m=rule.headroom_cap_m)
    surface = _surface(columns, window, ref, band_m=band_m, flat=flat)
    free = _headroom(
        columns, window, surface.z_m, body_bottom_m=rule.body_bottom_m, headroom_cap_m=rule.headroom_cap_m
    )
    supported = _supported(columns, window, surface, free.headroom_m, own, rule, band_m, known_surface, holes)
    headroom = fill_obstacle_holes(np.where(supported, free.headroom_m, 0.0))
    if holes is not None:
        headroom, supported = drop_specks(headroom, supported & own, holes.min_headroom_m)
    return Layer(
        kind=kind,
        storey=storey,
        origin_cell=(int(origin_cell[0]), int(origin_cell[1])),
        own=own,
        ref_z_m=ref,
        surface_z_m=surface.z_m.astype(np.float32),
        supported=supported,
        headroom_m=headroom,
        obstacle_offset=free.obstacle_offset,
    )


@dataclass(frozen=True)
class _WindowLeaves:
    """The full leaves in a layer's window from below its band to the top of its capped headroom."""

    origin_cell: tuple[int, int]
    """Deepest-level (i, j) of window cell [0, 0]."""
    shape: tuple[int, int]
    """(nx, ny) cells of the window."""
    idx: np.ndarray
    """(m,) int64, the leaves (indices into the full leaves)."""
    cell: np.ndarray
    """(m,) int64, the window cell of each leaf (flat index, ``ix * ny + iy``)."""
    z_m: np.ndarray
    """(m,) float64, local-frame height of each leaf's centre [m]."""


def _window_leaves(
    columns: LeafColumns, origin_cell: tuple[int, int], ref: np.ndarray, *, band_m: float, reach_m: float
) -> _WindowLeaves:
    """The leaves of the window at ``origin_cell`` (of ``ref``'s shape) whose centre lies from ``band_m`` and
    a leaf below ``ref`` up to ``band_m + reach_m`` and a leaf above it: the band and the headroom over it."""
    nx, ny = ref.shape
    leaf = columns.frame.leaf_size_m
    idx = columns.select(
        origin_cell, (nx, ny), float(ref.min()) - band_m - leaf, float(ref.max()) + band_m + reach_m + leaf
    )
    ij = columns.full.ijk[idx, :2]
    cell = (ij[:, 0] - origin_cell[0]).astype(np.int64) * ny + (ij[:, 1] - origin_cell[1])
    return _WindowLeaves(origin_cell, (nx, ny), idx, cell, columns.centre_z_m(idx))


@dataclass(frozen=True)
class _Surface:
    """The walking surface of a layer's window (arrays (nx, ny))."""

    has_surface: np.ndarray
    """bool, the cell holds a floor or stair leaf within the band."""
    z_m: np.ndarray
    """float32, surface height [m]."""


def _surface(
    columns: LeafColumns, window: _WindowLeaves, ref: np.ndarray, *, band_m: float, flat: bool
) -> _Surface:
    """Which cells of ``window`` hold a surface leaf within ``band_m`` of ``ref`` ((nx, ny) bool) and the
    surface height of every cell: ``ref`` itself where ``flat``, otherwise the mean height of the highest leaf
    of any class in the band, holes filled from the nearest measured cell (support, though, always needs
    floor or stair leaves)."""
    nx, ny = window.shape
    idx, cell = window.idx, window.cell
    near_ref = np.abs(window.z_m - ref.ravel()[cell]) <= band_m
    in_band = columns.is_surface[idx] & near_ref
    has_surface = np.zeros(nx * ny, dtype=bool)
    has_surface[cell[in_band]] = True
    if flat:
        return _Surface(has_surface.reshape(nx, ny), ref)
    # Any leaf near the expected surface can be trodden on: the wall stage may claim a riser that lines up
    # with a slab edge, which must not turn the step above it into an obstacle.
    highest = np.full(nx * ny, -np.inf)
    np.maximum.at(highest, cell[near_ref], columns.mean_m(idx[near_ref], 2))
    has_top = np.isfinite(highest).reshape(nx, ny)
    surface = _fill_from_nearest(np.where(has_top.ravel(), highest, ref.ravel()).reshape(nx, ny), has_top)
    return _Surface(has_surface.reshape(nx, ny), surface.astype(np.float32))


@dataclass(frozen=True)
class _Headroom:
    """The free height above a layer's surface (arrays (nx, ny, ...))."""

    headroom_m: np.ndarray
    """(nx, ny) float32, capped [m]."""
    obstacle_offset: np.ndarray
    """(nx, ny, 2) float32, :attr:`Layer.obstacle_offset` [cells]."""


def _headroom(
    columns: LeafColumns,
    window: _WindowLeaves,
    surface_z_m: np.ndarray,
    *,
    body_bottom_m: float,
    headroom_cap_m: float,
) -> _Headroom:
    """Headroom above ``surface_z_m`` ((nx, ny)) of every cell of ``window``, capped, and the xy offset of the
    leaf that bounds it from its cell's centre (NaN where none does).

    The lowest occupied leaf clearly above the surface bounds the free column, at the mean height of its
    points: the underside of a lintel or a soffit, seen from below, lies there and not at the leaf's lower
    face, which would cost a door up to a leaf of its height.
    """
    nx, ny = window.shape
    idx, cell, surface = window.idx, window.cell, surface_z_m.ravel()
    n = surface.shape[0]
    above = np.flatnonzero(window.z_m > surface[cell] + body_bottom_m)
    bottom = columns.mean_m(idx[above], 2)
    lowest = np.full(n, np.inf)
    np.minimum.at(lowest, cell[above], bottom)
    headroom = np.clip(lowest - surface, 0.0, headroom_cap_m).astype(np.float32)
    bounding = above[bottom == lowest[cell[above]]]
    obstacle = np.full((n, 2), np.nan, dtype=np.float32)
    frame = columns.frame
    centres = cell_centres(columns.full.ijk[idx[bounding], :2], frame.origin[:2], frame.leaf_size_m)
    obstacle[cell[bounding]] = frame.in_cells(columns.mean_m(idx[bounding], slice(0, 2)) - centres)
    return _Headroom(headroom.reshape(nx, ny), obstacle.reshape(nx, ny, 2))


def _supported(
    columns: LeafColumns,
    window: _WindowLeaves,
    surface: _Surface,
    headroom_m: np.ndarray,
    own: np.ndarray,
    rule: ColumnRule,
    band_m: float,
    known_surface: np.ndarray | None,
    holes: HoleRule | None,
) -> np.ndarray:
    """(nx, ny) bool, the cells of ``own`` that enough surface leaves around support (:func:`tolerate_holes`),
    those of ``known_surface`` and, with ``holes``, the floor's holes seen free (:func:`_close_seen_free`)."""
    supported = (
        tolerate_holes(
            surface.has_surface,
            window_cells=rule.support_window_cells,
            fraction=rule.support_fraction,
            # beyond its own cells a stair layer's window sees other surfaces (the flight below a landing),
            # which are not holes in its own scan
            blocked=(headroom_m < rule.blocked_below_m) | ~own,
        )
        & own
    )
    if known_surface is not None:
        # a hole beside a riser in a sparse scan, whose window sees the tread below outside the band
        supported |= known_surface & own
    if holes is not None:
        supported = (
            _close_seen_free(columns, window, supported, surface, headroom_m, holes, band_m) & own
        )
    return supported


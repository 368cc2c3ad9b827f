"""Walls (and pillars) among the full leaves of each storey, at any orientation (thesis 3.2.2 and 4.3.2).

A wall spans its storey from floor to ceiling and furniture does not. Whatever the wall's direction, a plane
face crosses every xy column it passes through over the whole clear height, so walls are found per column,
with no dominant axes and no line fitting: a column is wall where it holds leaves still to classify and,
with its 8 neighbours, covers ``min_height_fraction`` of the clear height (floor to the ceiling above it)
and touches the ceiling (:func:`app.enrich.wall_columns.column_cover`). A curved wall is a chain of such
columns like any other, and so is a wing turned off the main axes; :func:`wall_segments` describes them as
chains of straight segments. Between wall columns, a short stretch whose top hides behind the top of a stair
flight but whose own leaves stay tall is wall too (``max_hidden_top_m``).

Every unclaimed leaf of a wall column is wall, whatever its normal (wall edges, corners and the leaves where
a wall meets floor or ceiling fit horizontal planes), except a thin object such as a handrail fixed flush
on the face. A face that noise or its angle to the grid spreads over two columns leaves the second one
thin: its leaves are wall where a wall leaf lies beside them at the same height
(:func:`app.enrich.wall_columns.beside_wall`). Furniture in front of a wall hides the wall at its own
heights, so its leaves have no wall leaf beside them and stay obstacles.

Doors: a doorway's columns hold only the lintel, hanging from the ceiling. Within ``max_opening_m`` / 2 of a
wall column, the run of leaves hanging from the ceiling in a column that reaches it is wall, and nothing
below the run is: a shut leaf or a doorstop between the jambs stays an obstacle. The wall stage only labels
leaves; it never fills the empty opening, which stays free for the navigation graph.

Partitions that stop short of the ceiling (office screens of 1.2-1.8 m, shelving of 2.0-2.4 m) are
obstacles, not walls: they neither close a room nor carry anything, a route may pass round their ends, and
the graph blocks any occupied leaf above the floor whatever its class. Only what reaches the ceiling is
wall.

Two more sets of walls are added. Those of :mod:`app.enrich.wall_runs`, found on vertical runs of leaves
without storeys, hold where a storey, its floor or its ceiling went undetected (leaves outside every storey
are labelled by it too). The axis-aligned walls of :mod:`app.enrich.wall_axes` (histogram peaks of the
aligned frame verified by a Hough transform, with their lintels, doors and pillars) take, along a verified
line, columns that the cover tests miss where a scan is sparse or occluded.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.arrays import unique_ints_inverse
from app.config import WallConfig
from app.enrich.normals import ORIENT_HORIZONTAL
from app.enrich.wall_axes import CANDIDATE_DTYPE, detect_axis_walls
from app.enrich.wall_columns import (
    StoreyRows,
    WallGrid,
    beside_wall,
    column_cover,
    hanging_run,
    real_storeys,
    thin_attachments,
    wall_columns,
)
from app.enrich.wall_runs import run_walls
from app.frame import OctreeFrame, cells_containing
from app.protocols import StoreyLike


@dataclass(frozen=True)
class WallResult:
    """Wall leaves and the evidence behind them."""

    is_wall: np.ndarray
    """(n,) bool, leaf is a wall or pillar."""
    lines: tuple[np.ndarray, ...]
    """Per storey (order of ``storeys``; empty for landings) (m, 2, 2) int64 verified Hough segments of the
    axis-aligned walls, each two (i, j) endpoints in deepest-level cell coordinates."""
    candidates: tuple[np.ndarray, ...]
    """Per storey the axis-aligned walls found in the histograms, as
    :data:`app.enrich.wall_axes.CANDIDATE_DTYPE` records."""
    segments: tuple[np.ndarray, ...]
    """Per storey (m, 2, 2) int64 straight segments along the wall columns found at any orientation, (i, j)
    endpoints in deepest-level cell coordinates: one per ``min_wall_length_m`` of a wall's footprint, so a
    curved wall is a chain of them."""


def detect_walls(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                 storeys: tuple[StoreyLike, ...], available: np.ndarray, *, frame: OctreeFrame,
                 cfg: WallConfig) -> WallResult:
    """Label the wall and pillar leaves of every storey (landings are skipped).

    Parameters
    ----------
    ijk : (n, 3) int32
        Deepest-level cell coordinates of the full leaves (any rotation about z).
    orientation : (n,) int8
        ``ORIENT_*`` code of each leaf from :func:`app.enrich.normals.classify_orientation`.
    leaf_storey : (n,) int16
        Storey number of each leaf (``Storey.number``), -1 for none.
    storeys : tuple of Storey
        With local-frame ``floor_z_m`` and ``ceiling_z_m``.
    available : (n,) bool
        Leaves still to classify: not floor or ceiling. The others give each column its floor and ceiling.
    frame : OctreeFrame
        The octree's frame (leaf size, origin of cell row k = 0).
    cfg : WallConfig

    Returns
    -------
    WallResult
        The union of the walls found here at any orientation, those on vertical runs
        (:func:`app.enrich.wall_runs.run_walls`, also without storeys) and the axis-aligned walls of
        :func:`app.enrich.wall_axes.detect_axis_walls`. Horizontal leaves never make a column wall, but are
        wall in a wall column.

    Raises
    ------
    ValueError
        If the array shapes disagree.
    """
    n = ijk.shape[0]
    if ijk.shape != (n, 3) or not orientation.shape == leaf_storey.shape == available.shape == (n,):
        raise ValueError(f"detect_walls needs ijk (n, 3) and (n,) orientation/leaf_storey/available; got "
                         f"{ijk.shape}, {orientation.shape}, {leaf_storey.shape}, {available.shape}")
    no_lines = np.zeros((0, 2, 2), np.int64)
    real = real_storeys(storeys)
    if n == 0 or not real:
        # the runs need no storey: they hold where a storey, its floor or its ceiling went undetected
        is_wall = run_walls(ijk, orientation, available, frame=frame, cfg=cfg)
        none = tuple(no_lines for _ in storeys)
        return WallResult(is_wall, none, tuple(np.zeros(0, CANDIDATE_DTYPE) for _ in storeys), none)
    # the axis-aligned walls need neither the runs nor the columns: found on a second thread meanwhile
    # (numpy releases the GIL in both)
    with ThreadPoolExecutor(max_workers=1) as pool:
        axis_walls = pool.submit(detect_axis_walls, ijk, orientation, leaf_storey, storeys, available,
                                 frame=frame, cfg=cfg)
        is_wall = run_walls(ijk, orientation, available, frame=frame, cfg=cfg)
        lines = _column_walls(ijk, orientation, leaf_storey, real, available, is_wall, frame=frame, cfg=cfg)
        axis_wall, axis_lines, candidates = axis_walls.result()
    return WallResult(is_wall | axis_wall, axis_lines, candidates,
                      tuple(lines.get(s.number, no_lines) if not s.landing else no_lines for s in storeys))


def _column_walls(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                  real: list[tuple[StoreyLike, StoreyLike | None]], available: np.ndarray,
                  is_wall: np.ndarray, *, frame: OctreeFrame, cfg: WallConfig) -> dict[int, np.ndarray]:
    """Each real storey's wall columns and their leaves (added to ``is_wall`` in place); the storeys'
    wall segments by storey number."""
    grid = WallGrid.of(ijk, available)
    lines = {}
    for s, above in real:
        mine = np.flatnonzero((leaf_storey == s.number) & available)
        rows = StoreyRows.of(s, above, frame, grid.k_top)
        is_wall[mine], columns = _storey_walls(grid.cells(ijk, mine), orientation[mine] != ORIENT_HORIZONTAL,
                                               is_wall[mine], rows.slab(grid, ijk), grid.shape, rows,
                                               frame=frame, cfg=cfg)
        lines[s.number] = wall_segments(columns, frame=frame, cfg=cfg) + grid.lo[:2]
    return lines


def _storey_walls(cells: np.ndarray, upright: np.ndarray, on_run: np.ndarray, slab: np.ndarray,
                  shape: tuple[int, int], rows: StoreyRows, *, frame: OctreeFrame, cfg: WallConfig
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The wall leaves among one storey's available leaves and its wall columns.

    ``cells`` (m, 3) int64 are the leaves in grid cells, ``upright`` (m,) bool those not horizontal,
    ``on_run`` (m,) bool those already wall from the vertical runs, ``slab`` the storey's floor and ceiling
    cells (:meth:`StoreyRows.slab`). Returns the (m,) bool wall leaves and the (shape) bool wall columns.
    """
    cover = column_cover(cells[upright], slab, shape, rows, frame=frame, cfg=cfg)
    occupied = np.zeros(shape, dtype=bool)
    occupied[cells[:, 0], cells[:, 1]] = True
    columns, lintel = wall_columns(cover, occupied, frame=frame, cfg=cfg)
    in_wall = columns[cells[:, 0], cells[:, 1]] | on_run
    # a handrail flush on a face, seen along either axis of the grid
    for a in (0, 1):
        pick = np.flatnonzero(in_wall)
        in_wall[pick] &= ~thin_attachments(cells[pick], cells[~in_wall], a)
    in_wall |= beside_wall(cells, in_wall, columns)
    in_wall |= lintel[cells[:, 0], cells[:, 1]] & hanging_run(cells, cover.ceiling)
    return in_wall, columns


def wall_segments(columns: np.ndarray, *, frame: OctreeFrame, cfg: WallConfig) -> np.ndarray:
    """(m, 2, 2) int64 straight segments along the connected wall columns, (i, j) endpoints.

    Each 8-connected group of columns is cut along its principal direction into pieces of
    ``min_wall_length_m``; each piece is the extent of its columns along the piece's own principal direction
    through their centroid. A straight wall gives collinear pieces, a curved one a chain that follows it.

    Examples
    --------
    >>> image = np.zeros((30, 5), bool)
    >>> image[2:28, 2] = True
    >>> frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=0.1, depth=5)
    >>> wall_segments(image, frame=frame, cfg=WallConfig(min_wall_length_m=1.0)).tolist()
    [[[2, 2], [11, 2]], [[12, 2], [21, 2]], [[22, 2], [27, 2]]]
    """
    labels, count = ndimage.label(columns, structure=np.ones((3, 3), bool))
    if count == 0:
        return np.zeros((0, 2, 2), np.int64)
    i, j = np.nonzero(labels)
    group = labels[i, j] - 1
    axis = _principal_axes(group, count, i, j)
    t = i * axis[group, 0] + j * axis[group, 1]
    t0 = np.full(count, np.inf)
    np.minimum.at(t0, group, t)
    piece_cells = max(1.0, frame.in_cells(cfg.min_wall_length_m))
    piece = cells_containing(t, t0[group], piece_cells)
    _, key = unique_ints_inverse(group * (piece.max() + 1) + piece)
    m = int(key.max()) + 1
    axis = _principal_axes(key, m, i, j)
    size = np.bincount(key, None, m)[:, None]
    centre = np.stack([np.bincount(key, i, m), np.bincount(key, j, m)], axis=1) / size
    u = (i - centre[key, 0]) * axis[key, 0] + (j - centre[key, 1]) * axis[key, 1]
    lo, hi = np.full(m, np.inf), np.full(m, -np.inf)
    np.minimum.at(lo, key, u)
    np.maximum.at(hi, key, u)
    ends = centre[:, None, :] + np.stack([lo, hi], axis=1)[:, :, None] * axis[:, None, :]
    return np.rint(ends).astype(np.int64)


def _principal_axes(group: np.ndarray, count: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(count, 2) unit principal direction of the (i, j) cells of each group (ties: the i axis)."""
    n = np.bincount(group, None, count).astype(np.float64)
    mi, mj = np.bincount(group, i, count) / n, np.bincount(group, j, count) / n
    di, dj = i - mi[group], j - mj[group]
    sii, sjj, sij = (np.bincount(group, w, count) / n for w in (di * di, dj * dj, di * dj))
    angle = 0.5 * np.arctan2(2 * sij, sii - sjj)
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)

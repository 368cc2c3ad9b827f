"""The octree frame and the full leaves (one sort of the points' deepest-level Morton codes)."""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from app.config import OctreeConfig
from app.constants import MAX_OCTREE_DEPTH
from app.errors import InvalidConfig, InvalidPointCloud
from app.frame import OctreeFrame, length_of_cells
from app.octree.empty import empty_leaves
from app.octree.morton import decode, encode, sort_codes
from app.octree.neighbours import full_face_neighbours
from app.octree.types import FullLeaves, Octree, index_dtype

OUTER_PRODUCT_AXES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
"""Axis pairs of ``FullLeaves.sum_outer`` columns: xx, xy, xz, yy, yz, zz."""


def frame_for(mins: np.ndarray, maxs: np.ndarray, *, leaf_size_m: float, max_depth: int) -> OctreeFrame:
    """The smallest root cube of ``leaf_size_m * 2**depth`` that holds the box ``[mins, maxs]``.

    The cube's minimum corner is the box minimum, so deepest-level cells are aligned with the cloud.

    Parameters
    ----------
    mins, maxs : (3,) float
        Local-frame bounding box of the cloud [m].
    leaf_size_m : float
        Edge of a deepest-level leaf [m].
    max_depth : int
        Deepest level allowed.

    Raises
    ------
    InvalidPointCloud
        If the box is not finite or inverted, or needs more than ``max_depth`` levels.
    InvalidConfig
        If ``leaf_size_m`` is not a positive finite number.

    Examples
    --------
    >>> frame = frame_for(np.zeros(3), np.array([1.0, 0.3, 0.2]), leaf_size_m=0.25, max_depth=21)
    >>> frame.depth, frame.root_side_m
    (2, 1.0)
    """
    mins = np.asarray(mins, dtype=np.float64).reshape(3)
    maxs = np.asarray(maxs, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(mins)) and np.all(np.isfinite(maxs)) and np.all(maxs >= mins)):
        raise InvalidPointCloud(f"point cloud bounds are not a finite box: min {mins}, max {maxs}")
    if not (math.isfinite(leaf_size_m) and leaf_size_m > 0):
        raise InvalidConfig(f"octree leaf size must be a positive number of metres, got {leaf_size_m}")
    extent_m = float(np.max(maxs - mins))
    depth = 0
    while length_of_cells(2.0**depth, leaf_size_m) < extent_m and depth <= MAX_OCTREE_DEPTH:
        depth += 1
    if depth > max_depth:
        raise InvalidPointCloud(
            f"an extent of {extent_m:.1f} m needs octree depth >= {depth} at leaf size {leaf_size_m} m, "
            f"more than the allowed {max_depth}; use a larger leaf size or crop the cloud"
        )
    return OctreeFrame(origin=mins.copy(), leaf_size_m=float(leaf_size_m), depth=depth)


def point_bounds(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis minimum and maximum, (3,) float64 each (NaN if any coordinate is NaN).

    Column by column: three times faster than ``xyz.min(axis=0)`` on a C-ordered (n, 3) array.
    """
    mins = np.array([xyz[:, axis].min() for axis in range(3)], dtype=np.float64)
    maxs = np.array([xyz[:, axis].max() for axis in range(3)], dtype=np.float64)
    return mins, maxs


def _check_inside(mins: np.ndarray, maxs: np.ndarray, frame: OctreeFrame) -> None:
    """Raise :class:`InvalidPointCloud` unless the box ``[mins, maxs]`` is finite and inside the root cube."""
    if not (np.all(np.isfinite(mins)) and np.all(np.isfinite(maxs))):
        raise InvalidPointCloud("point coordinates contain NaN or infinity")
    # Rounding of the frame's own arithmetic may put the extreme points a few ulp outside.
    tolerance_m = 1e-9 * max(frame.root_side_m, float(np.max(np.abs(frame.origin))))
    cube_max = frame.origin + frame.root_side_m
    if np.any(mins < frame.origin - tolerance_m) or np.any(maxs > cube_max + tolerance_m):
        raise InvalidPointCloud(
            f"points span {mins}..{maxs} m, outside the octree root cube {frame.origin}..{cube_max} m; "
            "build the frame from these points (frame_for) or crop them"
        )


POINT_CHUNK = 16_384
"""Points encoded or summed per block: a block's temporaries stay in the CPU cache (twice as fast as
whole-cloud passes) and no point-sized temporary is allocated."""

_TABLE_MAX_DEPTH = 16
"""Deepest level whose per-axis Morton table (``2**depth`` int64, 512 KiB at 16) is built for encoding."""


def _axis_tables(depth: int) -> list[np.ndarray] | None:
    """Morton bits of every cell index along x, y and z at ``depth``, or None above ``_TABLE_MAX_DEPTH``."""
    if depth > _TABLE_MAX_DEPTH:
        return None
    index = np.arange(2**depth, dtype=np.int64)
    zeros = np.zeros_like(index)
    return [encode(np.column_stack([index, zeros, zeros])) << axis for axis in range(3)]


def _point_codes(xyz_local: np.ndarray, frame: OctreeFrame) -> np.ndarray:
    """Deepest-level Morton code of each point; points on the cube's max boundary clip into the last cell."""
    last_cell = 2**frame.depth - 1
    tables = _axis_tables(frame.depth)
    codes = np.empty(xyz_local.shape[0], dtype=np.int64)

    for start in range(0, xyz_local.shape[0], POINT_CHUNK):
        ijk = frame.cells_of(xyz_local[start : start + POINT_CHUNK])
        np.clip(ijk, 0, last_cell, out=ijk)
        block = codes[start : start + POINT_CHUNK]
        if tables is None:
            block[:] = encode(ijk)
            continue
        # three lookups in cache-sized tables instead of the bit spreading of morton.encode (3x faster)
        np.take(tables[0], ijk[:, 0], out=block)
        block |= tables[1][ijk[:, 1]]
        block |= tables[2][ijk[:, 2]]
    return codes


def build_full_leaves(
    xyz_local: np.ndarray, frame: OctreeFrame, *, min_points_per_leaf: int
) -> tuple[FullLeaves, np.ndarray]:
    """Group points into deepest-level leaves with counts and the sums needed for plane fitting.

    Parameters
    ----------
    xyz_local : (n, 3) float
        Local-frame point coordinates [m], inside the frame's root cube.
    frame : OctreeFrame
    min_points_per_leaf : int
        Leaves with fewer points are dropped (denoising); their points get leaf index -1.

    Returns
    -------
    full : FullLeaves
        Sorted by code; sums are of coordinates relative to ``frame.origin``.
    point_leaf : (n,) int32 (int64 from 2**31 points)
        Index into ``full`` of each point's leaf, -1 for points of dropped leaves.

    Raises
    ------
    InvalidPointCloud
        If ``xyz_local`` is not (n, 3), holds non-finite values or points outside the frame's root cube.

    Examples
    --------
    >>> frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=1.0, depth=1)
    >>> pts = np.array([[0.2, 0.2, 0.2], [0.4, 0.1, 0.3], [1.5, 0.5, 0.5]])
    >>> full, point_leaf = build_full_leaves(pts, frame, min_points_per_leaf=1)
    >>> full.codes.tolist(), full.counts.tolist(), point_leaf.tolist()
    ([0, 1], [2, 1], [0, 0, 1])
    >>> build_full_leaves(pts, frame, min_points_per_leaf=2)[1].tolist()
    [0, 0, -1]
    """
    full, point_leaf, _ = _full_leaves_and(xyz_local, frame, min_points_per_leaf, alongside=())
    return full, point_leaf


def _full_leaves_and(
    xyz_local: np.ndarray,
    frame: OctreeFrame,
    min_points_per_leaf: int,
    *,
    alongside: tuple[Callable[[np.ndarray], Any], ...],
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[FullLeaves, np.ndarray, list[Any]]:
    """:func:`build_full_leaves`, plus ``f(leaf codes)`` for each of ``alongside``.

    The ``alongside`` functions (and the decoding of the leaf codes) run on a second thread while this one
    accumulates the leaf sums, the longest step; numpy releases the GIL in both, so they share two cores.
    """
    if xyz_local.ndim != 2 or xyz_local.shape[1] != 3:
        raise InvalidPointCloud(f"points must be an (n, 3) array, got shape {xyz_local.shape}")
    if xyz_local.size:
        _check_inside(*(bounds or point_bounds(xyz_local)), frame)
    # One sort of int64 keys; the runs of equal sorted keys are the leaves.
    sorted_codes, order = sort_codes(_point_codes(xyz_local, frame), frame.depth)
    is_first = np.empty(sorted_codes.shape, dtype=bool)
    is_first[:1] = True
    np.not_equal(sorted_codes[1:], sorted_codes[:-1], out=is_first[1:])
    starts = np.flatnonzero(is_first)
    leaf_codes = sorted_codes[starts]
    del sorted_codes
    leaf_of_sorted = np.cumsum(is_first, dtype=index_dtype(len(is_first)))
    leaf_of_sorted -= 1
    del is_first
    point_leaf = np.empty_like(leaf_of_sorted)
    point_leaf[order] = leaf_of_sorted
    del order, leaf_of_sorted
    counts = np.diff(starts, append=point_leaf.shape[0])
    keep = counts >= min_points_per_leaf
    kept_codes = leaf_codes if keep.all() else leaf_codes[keep]
    with ThreadPoolExecutor(max_workers=1) as pool:
        pending = [pool.submit(job, kept_codes) for job in (decode, *alongside)]
        sum_xyz, sum_outer = _leaf_sums(xyz_local, frame, point_leaf, leaf_codes.shape[0])
        ijk, *results = [job.result() for job in pending]
    if not keep.all():
        # Renumber kept leaves 0..m-1 and send points of dropped leaves to -1 in one gather.
        point_leaf = np.where(keep, np.cumsum(keep) - 1, -1).astype(point_leaf.dtype)[point_leaf]
        counts, sum_xyz, sum_outer = counts[keep], sum_xyz[keep], sum_outer[keep]
    full = FullLeaves(codes=kept_codes, ijk=ijk, counts=counts.astype(np.int64, copy=False),
                      sum_xyz=sum_xyz, sum_outer=sum_outer)
    return full, point_leaf, results


def _leaf_sums(
    xyz_local: np.ndarray, frame: OctreeFrame, point_leaf: np.ndarray, n_leaves: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per-leaf sums of x, y, z (n_leaves, 3) and of xx, xy, xz, yy, yz, zz (n_leaves, 6), float64 [m, m^2].

    Points are summed block by block in input order with ``np.add.at``, so no point-sized temporary is
    needed (measured: 15 % less CPU than nine whole-cloud ``bincount`` passes, which need 32 bytes/point of
    temporaries, and 5x less than ``np.add.at`` on the (n, 3) block at once).
    """
    sum_xyz = np.zeros((n_leaves, 3), dtype=np.float64)
    sum_outer = np.zeros((n_leaves, 6), dtype=np.float64)
    for start in range(0, point_leaf.shape[0], POINT_CHUNK):
        relative = xyz_local[start : start + POINT_CHUNK] - frame.origin
        leaves = point_leaf[start : start + POINT_CHUNK]
        for axis in range(3):
            np.add.at(sum_xyz[:, axis], leaves, relative[:, axis])
        for column, (a, b) in enumerate(OUTER_PRODUCT_AXES):
            np.add.at(sum_outer[:, column], leaves, relative[:, a] * relative[:, b])
    return sum_xyz, sum_outer


def build_octree(xyz_local: np.ndarray, cfg: OctreeConfig, frame: OctreeFrame | None = None) -> Octree:
    """Full leaves, maximal empty leaves and the point-to-leaf index of a local-frame cloud.

    ``frame`` defaults to :func:`frame_for` the cloud's bounding box. A column-major ``xyz_local`` (as
    from :func:`app.align.to_local_columns`) is read fastest.

    Raises
    ------
    InvalidPointCloud
        If the cloud is empty, not finite or too large for ``cfg.max_depth`` at ``cfg.leaf_size_m``.
    """
    return build_octree_and_neighbours(xyz_local, cfg, frame, with_neighbours=False)[0]


def build_octree_and_neighbours(
    xyz_local: np.ndarray,
    cfg: OctreeConfig,
    frame: OctreeFrame | None = None,
    *,
    with_neighbours: bool = True,
) -> tuple[Octree, np.ndarray | None]:
    """:func:`build_octree` and the full leaves' face neighbours, found while the leaf sums accumulate.

    Returns
    -------
    octree : Octree
    face : (m, 6) int32 (int64 from 2**31 leaves) or None
        :func:`app.octree.neighbours.full_face_neighbours` of ``octree.full.codes``; None without
        ``with_neighbours``.

    Raises
    ------
    InvalidPointCloud
        As :func:`build_octree`.
    """
    if xyz_local.shape[0] == 0:
        raise InvalidPointCloud("cannot build an octree of an empty point cloud")
    bounds = point_bounds(xyz_local)
    if frame is None:
        frame = frame_for(*bounds, leaf_size_m=cfg.leaf_size_m, max_depth=cfg.max_depth)
    depth = frame.depth
    alongside: tuple[Callable[[np.ndarray], Any], ...] = (lambda codes: empty_leaves(codes, depth),)
    if with_neighbours:
        alongside += (full_face_neighbours,)
    full, point_leaf, (empty, *face) = _full_leaves_and(
        xyz_local, frame, cfg.min_points_per_leaf, alongside=alongside, bounds=bounds
    )
    octree = Octree(frame=frame, full=full, empty=empty, point_leaf=point_leaf)
    return octree, (face[0] if face else None)

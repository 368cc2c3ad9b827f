"""Array containers of the linear octree (shapes and dtypes are part of the contract).

:class:`OctreeFrame` is defined with the other frame conversions in :mod:`app.frame` and re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.frame import OctreeFrame

__all__ = ["EmptyLeaves", "FullLeaves", "Octree", "OctreeFrame", "index_dtype"]


@dataclass(frozen=True)
class FullLeaves:
    """Occupied leaves, all at the deepest level ``frame.depth``, sorted by Morton code.

    Sums are of local-frame coordinates in metres relative to ``frame.origin`` so the covariance of any union
    of leaves follows without a second pass over the points.
    """

    codes: np.ndarray
    """(n,) int64, Morton codes at level ``depth``, strictly increasing."""
    ijk: np.ndarray
    """(n, 3) int32, integer cell coordinates at level ``depth``."""
    counts: np.ndarray
    """(n,) int64, points per leaf (>= min_points_per_leaf)."""
    sum_xyz: np.ndarray
    """(n, 3) float64, sums of x, y, z [m]."""
    sum_outer: np.ndarray
    """(n, 6) float64, sums of xx, xy, xz, yy, yz, zz [m^2]."""

    def __len__(self) -> int:
        return int(self.codes.shape[0])


@dataclass(frozen=True)
class EmptyLeaves:
    """Maximal empty octants: the complement of the full leaves inside the root cube."""

    codes: np.ndarray
    """(m,) int64, Morton codes at their own level."""
    levels: np.ndarray
    """(m,) int8, level of each leaf (0 = root cube, depth = leaf size)."""

    def __len__(self) -> int:
        return int(self.codes.shape[0])


@dataclass(frozen=True)
class Octree:
    """Full and empty leaves of one building plus the point-to-leaf index."""

    frame: OctreeFrame
    full: FullLeaves
    empty: EmptyLeaves
    point_leaf: np.ndarray
    """(n_points,) int32 (int64 from 2**31 points), index into ``full`` of each input point's leaf (see
    :func:`index_dtype`); -1 for points in denoised leaves."""


def index_dtype(count: int) -> np.dtype:
    """The smallest signed integer type of indices into ``count`` items, with -1 for none.

    Point-sized and leaf-sized index arrays are int32 below 2**31 items: half the memory of int64 (4 bytes a
    point for ``Octree.point_leaf``, 24 bytes a leaf for face neighbours), and numpy indexes with either.

    >>> index_dtype(5_000_000), index_dtype(2**31)
    (dtype('int32'), dtype('int64'))
    """
    return np.dtype(np.int32) if count <= np.iinfo(np.int32).max else np.dtype(np.int64)

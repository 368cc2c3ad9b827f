"""The building's frames and every conversion between metres and cells.

Below every stage and every consumer (storage, routing, API, viewer): they all map between the input
coordinates of a cloud and the local frame its octree, leaves and graph live in with :class:`LocalFrame`, and
between local metres and the octree's cells with :class:`OctreeFrame`. Grids that are not the octree's (the
graph's clearance rasters, the viewer's coarser cells) use the module functions, with the same rules.

Rounding rules
--------------
A cell ``i`` of edge ``cell_m`` covers ``origin + cell_m * [i, i + 1)``.

* A **position** maps to the cell that contains it: ``floor((p - origin) / cell_m)``
  (:func:`cells_containing`); a cell maps back to its centre, ``origin + (i + 0.5) * cell_m``
  (:func:`cell_centres`).
* A **length** in metres maps to the *nearest* whole number of cells, ties to even (Python's ``round``):
  :func:`count_cells`. A configured window, band or reach is a length that a grid can only approximate.

Where a stage needs another rule it says so through a named function, never through inline arithmetic:

* :func:`cells_covering` (``ceil``): the fewest whole cells that span at least the length: a headroom or a
  slab thickness that must be cleared in full. With ``whole_exact=True`` a length a hair (1e-9 cells) above
  a whole number of cells counts as that number: a tolerance that is a whole number of leaves must not
  grow by one from float error.
* :func:`power_of_two_cells_within`: the largest power of two of whole cells that fits in the length (the
  same tolerance): the block of an octree level no larger than a configured node size.
* :func:`cells_centred_in`: the cells whose *centre* lies in a range of positions (``ceil(x - 0.5)`` to
  ``floor(x - 0.5)``): the rows of leaves a height band holds, the cells of a footprint.
* :func:`first_line_at_or_above`: the first grid line at or above a position (``ceil``, with the same
  tolerance): the first row of cells that starts at or above a height.
* :func:`cell_corners`, :func:`length_of_cells`: a cell index to its minimum corner, a number of cells to
  metres (exact, no rounding).
* :func:`cells_within` (``floor``, with 1e-9 of tolerance for lengths that are whole cells up to float
  error): the most whole cells that fit inside the length: a gap that may be bridged must not get longer.
* :func:`length_in_cells`: the length as a fraction of cells, for thresholds compared with counts or
  continuous cell coordinates.
* :func:`nearest_grid_lines`: a position that lies on the grid's lines up to float error (the corner of an
  octree node on a raster of the same leaf) snaps to the nearest line.

The compiled routing kernels (:mod:`app.routing.kernels`, :mod:`app.routing.snapping`) cannot call these
numpy functions: they write the position rule of :func:`cells_containing` inline, say so where they do, and
``tests/test_routing_kernels.py`` checks that they pick the same cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from app import align

_PIVOT = np.zeros(2)

#: a length this close below a whole number of cells counts as that number (float error of m -> cells)
WHOLE_CELL_TOLERANCE = 1e-9


@dataclass(frozen=True)
class LocalFrame:
    """Input coordinates -> local frame: ``local = R(-rotation) @ (xyz - origin)``."""

    origin: np.ndarray
    """(3,) float64, input coordinates of the local origin (the cloud minimum)."""
    rotation_rad: float
    """Rotation about z that aligns the building with the axes."""

    @classmethod
    def from_degrees(cls, origin_xyz: Any, rotation_deg: float) -> LocalFrame:
        """The frame as it is stored: origin (3,) and rotation in degrees (buildings row, summary.json)."""
        return cls(origin=np.asarray(origin_xyz, np.float64), rotation_rad=math.radians(float(rotation_deg)))

    def to_local(self, xyz: np.ndarray) -> np.ndarray:
        return align.rotate_about_z(xyz - self.origin, -self.rotation_rad, _PIVOT)

    def to_local_columns(self, xyz: np.ndarray) -> np.ndarray:
        """:meth:`to_local` with the same values, column-major and faster (for the whole cloud)."""
        return align.to_local_columns(xyz, self.origin, -self.rotation_rad)

    def to_input(self, local: np.ndarray) -> np.ndarray:
        return (
            align.rotate_about_z(np.asarray(local, dtype=np.float64), self.rotation_rad, _PIVOT) + self.origin
        )


def cells_containing(position_m: Any, origin_m: Any, cell_m: Any) -> np.ndarray:
    """int64 index of the cell that contains each position (``floor``; broadcast like the inputs).

    Parameters
    ----------
    position_m : (..., d) float
        Positions [m].
    origin_m : (d,) or broadcastable float
        Minimum corner of cell 0 [m].
    cell_m : float or broadcastable
        Cell edge [m], > 0.

    Returns
    -------
    (..., d) int64

    Examples
    --------
    >>> cells_containing(np.array([[0.0, 0.099, -0.01]]), np.zeros(3), 0.1).tolist()
    [[0, 0, -1]]
    """
    return np.floor((np.asarray(position_m) - origin_m) / cell_m).astype(np.int64)


def cell_centres(cells: Any, origin_m: Any, cell_m: Any) -> np.ndarray:
    """(..., d) float64 centre of each cell index [m]: ``origin + (cells + 0.5) * cell_m``.

    >>> cell_centres(np.array([0, 2]), 1.0, 0.5).tolist()
    [1.25, 2.25]
    """
    return origin_m + (np.asarray(cells) + 0.5) * cell_m


def cell_corners(cells: Any, origin_m: Any, cell_m: Any) -> np.ndarray:
    """(..., d) float64 minimum corner of each cell index [m]: ``origin + cells * cell_m``.

    >>> cell_corners(np.array([0, 3]), 1.0, 0.5).tolist()
    [1.0, 2.5]
    """
    return origin_m + np.asarray(cells) * cell_m


def cells_centred_in(lo_m: Any, hi_m: Any, origin_m: Any, cell_m: Any) -> tuple[np.ndarray, np.ndarray]:
    """First cell and the end (exclusive) of the cells whose centre lies in ``[lo_m, hi_m]`` (int64 each).

    A centre on either bound counts as inside. Where no centre lies in the range, ``stop <= first``.

    Parameters
    ----------
    lo_m, hi_m : (..., d) float
        Bounds of the range [m].
    origin_m : (d,) or broadcastable float
        Minimum corner of cell 0 [m].
    cell_m : float
        Cell edge [m], > 0.

    Returns
    -------
    first, stop : (..., d) int64

    Examples
    --------
    >>> [v.tolist() for v in cells_centred_in(np.array([0.25, 0.3]), np.array([1.25, 1.2]), 0.0, 0.5)]
    [[0, 1], [3, 2]]
    """
    first = np.ceil((np.asarray(lo_m) - origin_m) / cell_m - 0.5).astype(np.int64)
    stop = np.floor((np.asarray(hi_m) - origin_m) / cell_m - 0.5).astype(np.int64) + 1
    return first, stop


def first_line_at_or_above(position_m: Any, origin_m: Any, cell_m: Any) -> np.ndarray:
    """int64 index of the first grid line at or above each position (``ceil``; a position a hair above a
    line from float error counts as on it): the first cell that starts at or above the position.

    >>> first_line_at_or_above(np.array([0.3, 0.31, 0.3000000000001]), 0.0, 0.1).tolist()
    [3, 4, 3]
    """
    return np.ceil((np.asarray(position_m) - origin_m) / cell_m - WHOLE_CELL_TOLERANCE).astype(np.int64)


def cell_span(lo_m: Any, hi_m: Any, origin_m: Any, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """First cell and the end (exclusive) of the cells that meet the box ``[lo_m, hi_m]`` (int64 each).

    >>> [v.tolist() for v in cell_span(np.array([0.15]), np.array([0.3]), np.zeros(1), 0.1)]
    [[1], [3]]
    """
    first = cells_containing(lo_m, origin_m, cell_m)
    stop = np.ceil((np.asarray(hi_m) - origin_m) / cell_m).astype(np.int64)
    return first, stop


def nearest_grid_lines(position_m: Any, origin_m: Any, cell_m: float) -> np.ndarray:
    """float64 index of the grid line nearest to each position (``rint``: for points on the lines up to
    float error, such as the corner of an octree node on a raster of its leaf).

    >>> nearest_grid_lines(np.array([0.2999999, 0.61]), 0.0, 0.1).tolist()
    [3.0, 6.0]
    """
    return np.round((np.asarray(position_m) - origin_m) / cell_m)


def count_cells(length_m: float, cell_m: float, *, minimum: int = 0) -> int:
    """The nearest whole number of cells to ``length_m`` (ties to even), at least ``minimum``.

    >>> count_cells(0.25, 0.1), count_cells(0.14, 0.1), count_cells(0.01, 0.1, minimum=1)
    (2, 1, 1)
    """
    return max(minimum, round(float(length_m / cell_m)))


def cells_covering(length_m: Any, cell_m: float, *, whole_exact: bool = False) -> Any:
    """The fewest whole cells that span at least ``length_m`` (``ceil``): an int for a scalar length, int64
    for an array. With ``whole_exact``, a length a hair above a whole number of cells from float error counts
    as that number.

    >>> cells_covering(0.21, 0.1), cells_covering(0.2, 0.1), cells_covering(np.array([0, 0.31]), 0.1).tolist()
    (3, 2, [0, 4])
    >>> cells_covering(1.05, 0.15), cells_covering(1.05, 0.15, whole_exact=True)   # 1.05 / 0.15 = 7 + 1e-15
    (8, 7)
    """
    ratio = np.asarray(length_m) / cell_m
    cells = np.ceil(ratio - WHOLE_CELL_TOLERANCE if whole_exact else ratio).astype(np.int64)
    return int(cells) if cells.ndim == 0 else cells


def power_of_two_cells_within(length_m: float, cell_m: float) -> int:
    """The largest power of two of whole cells that fits in ``length_m`` (a length a hair below it from float
    error counts as reaching it).

    Raises
    ------
    ValueError
        If ``length_m`` is shorter than a cell.

    Examples
    --------
    >>> [power_of_two_cells_within(length_m, 0.1) for length_m in (0.8, 0.79, 0.1)]
    [8, 4, 1]
    """
    exponent = math.floor(math.log2(length_m / cell_m) + WHOLE_CELL_TOLERANCE)
    if exponent < 0:
        raise ValueError(f"no whole cell of {cell_m} m fits in {length_m} m")
    return int(2**exponent)


def cells_within(length_m: float, cell_m: float) -> int:
    """The most whole cells that fit in ``length_m`` (``floor``; a length a hair below a whole number of cells
    from float error counts as that number).

    >>> cells_within(0.3, 0.1), cells_within(0.29, 0.1)
    (3, 2)
    """
    return int(np.floor(length_m / cell_m + WHOLE_CELL_TOLERANCE))


def length_in_cells(length_m: Any, cell_m: float) -> Any:
    """``length_m`` in cells, unrounded (a threshold compared with counts of cells)."""
    return length_m / cell_m


def length_of_cells(cells: Any, cell_m: float) -> Any:
    """The length of ``cells`` cells in metres (any real number of cells)."""
    return cells * cell_m


@dataclass(frozen=True)
class OctreeFrame:
    """Where the root cube sits in the local (aligned) frame, and its cells.

    Integer cell ``(i, j, k)`` at the deepest level covers
    ``origin + leaf_size_m * [i, i+1) x [j, j+1) x [k, k+1)``. Root cube side = ``leaf_size_m * 2**depth``.
    The methods convert between local metres and these cells by the rules of the module docstring.
    """

    origin: np.ndarray
    """(3,) float64, local-frame coordinates of the root cube's minimum corner [m]."""
    leaf_size_m: float
    depth: int

    @property
    def root_side_m(self) -> float:
        return self.leaf_size_m * float(2**self.depth)

    @property
    def leaf_area_m2(self) -> float:
        """Area of a leaf's face [m^2]."""
        return self.leaf_size_m**2

    def cells_of(self, xyz_m: np.ndarray) -> np.ndarray:
        """(n, 3) int64 deepest-level cell containing each local-frame point (n, 3), unclipped.

        >>> OctreeFrame(np.zeros(3), 0.5, 2).cells_of(np.array([[0.4, 1.0, -0.1]])).tolist()
        [[0, 2, -1]]
        """
        return cells_containing(xyz_m, self.origin, self.leaf_size_m)

    def row_of(self, z_m: float) -> int:
        """The cell row k that contains the local-frame height ``z_m``."""
        return int(cells_containing(z_m, self.origin[2], self.leaf_size_m))

    def centres(self, ijk: np.ndarray) -> np.ndarray:
        """(n, 3) float64 local-frame centres of deepest-level cells (n, 3)."""
        return cell_centres(ijk, self.origin, self.leaf_size_m)

    def centre_z(self, k: Any) -> Any:
        """Local-frame height of the centre of cell row(s) ``k`` [m]."""
        return cell_centres(k, self.origin[2], self.leaf_size_m)

    def rows_centred_in(self, z_lo_m: float, z_hi_m: float) -> tuple[int, int]:
        """First row and the end (exclusive) of the rows whose centre lies in ``[z_lo_m, z_hi_m]``
        (:func:`cells_centred_in`).

        >>> OctreeFrame(np.zeros(3), 0.1, 4).rows_centred_in(0.05, 0.3)
        (0, 3)
        """
        first, stop = cells_centred_in(z_lo_m, z_hi_m, self.origin[2], self.leaf_size_m)
        return int(first), int(stop)

    def cells_centred_in(self, lo_m: Any, hi_m: Any, axes: slice | int) -> tuple[np.ndarray, np.ndarray]:
        """:func:`cells_centred_in` of the cells along ``axes`` (an axis or a slice of them)."""
        return cells_centred_in(lo_m, hi_m, self.origin[axes], self.leaf_size_m)

    def row_at_or_above(self, z_m: float) -> int:
        """The first row that starts at or above the local-frame height ``z_m``
        (:func:`first_line_at_or_above`).

        >>> frame = OctreeFrame(np.zeros(3), 0.05, 4)
        >>> frame.row_at_or_above(1.1), frame.row_at_or_above(1.11)
        (22, 23)
        """
        return int(first_line_at_or_above(z_m, self.origin[2], self.leaf_size_m))

    def centre_along(self, index: Any, axis: int) -> np.ndarray:
        """Local-frame coordinate along ``axis`` of the centre of cell(s) ``index`` [m]."""
        return cell_centres(index, self.origin[axis], self.leaf_size_m)

    def cells(self, length_m: float, *, minimum: int = 0) -> int:
        """:func:`count_cells` of a length: the nearest whole number of leaves, at least ``minimum``."""
        return count_cells(length_m, self.leaf_size_m, minimum=minimum)

    def window_cells(self, length_m: float) -> int:
        """The odd number of leaves of a window about ``length_m`` wide that is centred on its cell: the
        nearest whole number (:meth:`cells`, at least 1), an even one made odd by one more.

        >>> frame = OctreeFrame(np.zeros(3), 0.1, 4)
        >>> frame.window_cells(0.3), frame.window_cells(0.4), frame.window_cells(0.01)
        (3, 5, 1)
        """
        cells = self.cells(length_m, minimum=1)
        return cells + 1 - cells % 2

    def cells_covering(self, length_m: float, *, whole_exact: bool = False) -> int:
        """:func:`cells_covering`: the fewest whole leaves that span at least ``length_m``."""
        return int(cells_covering(length_m, self.leaf_size_m, whole_exact=whole_exact))

    def power_of_two_cells_within(self, length_m: float) -> int:
        """:func:`power_of_two_cells_within`: the largest power of two of whole leaves that fits in
        ``length_m`` (the edge, in leaves, of the largest octree node no longer than ``length_m``)."""
        return power_of_two_cells_within(length_m, self.leaf_size_m)

    def leaves_covering_area(self, area_m2: float) -> int:
        """The fewest whole leaf faces that cover at least ``area_m2`` (``ceil``)."""
        return int(cells_covering(area_m2, self.leaf_area_m2))

    def in_cells(self, length_m: Any) -> Any:
        """:func:`length_in_cells`: ``length_m`` in leaves, unrounded."""
        return length_in_cells(length_m, self.leaf_size_m)

    def length_m(self, cells: Any) -> Any:
        """A length of ``cells`` leaves in metres (any real number of leaves)."""
        return length_of_cells(cells, self.leaf_size_m)

    def leaves_in_area(self, area_m2: float) -> float:
        """How many leaf faces ``area_m2`` holds, unrounded."""
        return area_m2 / self.leaf_size_m**2

    def area_m2(self, leaves: Any) -> Any:
        """The area of ``leaves`` leaf faces [m^2]."""
        return leaves * self.leaf_size_m**2

"""Full leaves as vertical xy columns: the next occupied leaf above or below, and z bands of leaves.

One sorted array of ``column * nk + k`` keys answers "what is the nearest occupied leaf above (below) this
cell in its column" for many cells with one ``searchsorted``, which is the 2D-occupancy question behind
headroom (is there free space above a floor?) and behind the trajectory rule (what did the scanner walk on?).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.arrays import unique_ints_inverse

BAND_FRACTION = 0.1
"""A bin joins a peak's band while it holds at least this share of the peak's count: noise spreads a surface
over a few bins, and the wall background between surfaces stays far below a floor's share."""


@dataclass(frozen=True)
class WindowColumns:
    """The xy columns of the cells of a raster window, for :class:`VerticalIndex` queries."""

    cols: np.ndarray
    """(m,) int64, column id of each cell (meaningless outside the leaves' columns)."""
    inside: np.ndarray
    """(m,) bool, the cell lies within the leaves' columns (the others hold no leaf)."""


class VerticalIndex:
    """Column and z-row lookups over the full leaves of one octree.

    Parameters
    ----------
    ijk : (n, 3) integer array
        Deepest-level cell coordinates of the full leaves (n >= 1).
    column_cells : int
        Edge of one xy column in cells. Sparse scans hold about one point per leaf, so a surface misses a
        third of the single-cell columns; 2x2-cell columns still see it in almost all.

    Examples
    --------
    >>> index = VerticalIndex(np.array([[0, 0, 0], [0, 0, 5], [1, 0, 2]]))
    >>> index.gap_above(index.col[:1], 0).tolist(), index.gap_below(index.col[:1], 5).tolist()
    ([5], [5])
    """

    def __init__(self, ijk: np.ndarray, column_cells: int = 1) -> None:
        cells = np.asarray(ijk, dtype=np.int64)
        self.column_cells = column_cells
        # per-axis reductions: an axis-0 reduction over an (n, 3) array is ~10x slower
        self.cell_min = np.array([cells[:, axis].min() for axis in range(3)])
        cell_max = np.array([cells[:, axis].max() for axis in range(3)])
        self.shape = (cell_max - self.cell_min) // [column_cells, column_cells, 1] + 1
        self.nk = int(self.shape[2])
        self.k0 = int(self.cell_min[2])
        self.kb = cells[:, 2] - self.k0
        """(n,) int64, z row of each leaf counted from the lowest row."""
        self.col = self._columns(cells)
        """(n,) int64, xy column id of each leaf."""
        self._keys = np.sort(self.col * self.nk + self.kb)
        # rows fit int16 in any building, and numpy sorts int16 stably by radix sort in linear time
        rows = self.kb.astype(np.int16) if self.nk <= np.iinfo(np.int16).max else self.kb
        self._by_row = np.argsort(rows, kind="stable")
        self._row_start = np.concatenate([[0], np.cumsum(np.bincount(self.kb, minlength=self.nk))])

    def _columns(self, cells: np.ndarray) -> np.ndarray:
        i = (cells[:, 0] - self.cell_min[0]) // self.column_cells
        j = (cells[:, 1] - self.cell_min[1]) // self.column_cells
        return i * self.shape[1] + j

    def band_leaves(self, lo: int, hi: int) -> np.ndarray:
        """Indices of the leaves in z rows ``lo .. hi`` (inclusive)."""
        return self._by_row[self._row_start[lo] : self._row_start[hi + 1]]

    def gap_above(self, cols: np.ndarray, k: int | np.ndarray) -> np.ndarray:
        """Rows from ``k`` up to the next occupied leaf in each column (>= 1), -1 where there is none."""
        query = cols * self.nk + k
        pos = np.searchsorted(self._keys, query, side="right")
        nxt = self._keys[np.minimum(pos, self._keys.shape[0] - 1)]
        same = (pos < self._keys.shape[0]) & (nxt // self.nk == cols)
        return np.where(same, nxt - query, -1)

    def gap_below(self, cols: np.ndarray, k: int | np.ndarray) -> np.ndarray:
        """Rows from ``k`` down to the next occupied leaf in each column (>= 1), -1 where there is none."""
        query = cols * self.nk + k
        pos = np.searchsorted(self._keys, query, side="left") - 1
        prev = self._keys[np.maximum(pos, 0)]
        same = (pos >= 0) & (prev // self.nk == cols)
        return np.where(same, query - prev, -1)

    def band_gaps(
        self, lo: int, hi: int, candidates: np.ndarray, skip_rows: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Candidate leaves in rows ``lo .. hi`` with the free rows above and below their band, per column.

        Parameters
        ----------
        lo, hi : int
            Rows of the band.
        candidates : (n,) bool
            Leaves that may form the surface.
        skip_rows : int
            Rows right beyond the band that are not searched: the surface's own noise leaves lie there.

        Returns
        -------
        leaves : (b,) int64
            Indices of the candidate leaves in the band.
        up, down : (b,) int64
            Rows from the skipped zone to the next occupied leaf above / below in the leaf's column, -1 where
            there is none (a surface with nothing at all above is a roof seen from below, not a floor).
        """
        band = self.band_leaves(lo, hi)
        leaves = band[candidates[band]]
        # one query per column, in key order: searchsorted on sorted queries walks the keys cache-friendly
        cols, leaf_col = unique_ints_inverse(self.col[leaves])
        up = self.gap_above(cols, hi + skip_rows)[leaf_col]
        down = self.gap_below(cols, lo - skip_rows)[leaf_col]
        return leaves, up, down

    def window_columns(self, origin_cell: tuple[int, int], shape: tuple[int, int]) -> WindowColumns:
        """The columns of the cells of an xy window: deepest-level cells ``origin_cell + [0, shape)``,
        flattened row-major (single-cell columns only)."""
        i = np.arange(shape[0], dtype=np.int64) + (origin_cell[0] - self.cell_min[0])
        j = np.arange(shape[1], dtype=np.int64) + (origin_cell[1] - self.cell_min[1])
        inside = ((i >= 0) & (i < self.shape[0]))[:, None] & ((j >= 0) & (j < self.shape[1]))[None, :]
        return WindowColumns(cols=(i[:, None] * self.shape[1] + j[None, :]).ravel(), inside=inside.ravel())

    def any_from_row(self, window: WindowColumns, first: int) -> np.ndarray:
        """Which window cells hold a leaf in deepest-level row ``first`` or above ((m,) bool)."""
        kb = min(max(first - self.k0, 0), self.nk) - 1  # within the column's own key range
        return window.inside & (self.gap_above(window.cols, kb) > 0)

    def highest_below_row(self, window: WindowColumns, stop: int) -> np.ndarray:
        """Deepest-level row of the highest leaf below row ``stop`` in each window cell ((m,) int64, -1 where
        there is none)."""
        kb = min(max(stop - self.k0, 0), self.nk)
        gap = self.gap_below(window.cols, kb)
        return np.where(window.inside & (gap > 0), kb - gap + self.k0, -1)

    def surface_below(self, cells: np.ndarray) -> np.ndarray:
        """Row of the highest occupied leaf strictly below each cell in its column, -1 where none.

        Parameters
        ----------
        cells : (m, 3) int64
            Deepest-level cell coordinates (may lie outside the leaves' bounding box).
        """
        relative = (cells - self.cell_min) // [self.column_cells, self.column_cells, 1]
        inside = np.all((relative[:, :2] >= 0) & (relative[:, :2] < self.shape[:2]), axis=1)
        inside &= relative[:, 2] > 0
        cols = relative[inside, 0] * self.shape[1] + relative[inside, 1]
        rows = np.minimum(relative[inside, 2], self.nk)
        surface = np.full(cells.shape[0], -1, np.int64)
        gap = self.gap_below(cols, rows)
        surface[inside] = np.where(gap > 0, rows - gap, -1)
        return surface


def level_band(counts: np.ndarray, peak: int, max_half: int) -> tuple[int, int]:
    """Rows around ``peak`` holding at least ``BAND_FRACTION`` of its count, at most ``max_half`` each side.

    Examples
    --------
    >>> level_band(np.array([1, 30, 100, 60, 2, 90]), 2, 2)
    (1, 3)
    """
    floor_count = BAND_FRACTION * counts[peak]
    lo = peak
    while lo > 0 and peak - lo < max_half and counts[lo - 1] >= floor_count:
        lo -= 1
    hi = peak
    while hi < counts.shape[0] - 1 and hi - peak < max_half and counts[hi + 1] >= floor_count:
        hi += 1
    return lo, hi

"""Stair evidence from the sequence of treads: walking surfaces between two levels that rise in risers.

A tread is the top of what stands in its column with open space above it. In every storey band the lowest
such surface above the floor gives a height map (the leaves' mean point height, finer than the leaf). Cells
whose neighbours differ in height by at most a riser are joined; flat expanses larger than a landing are
levels (floors, mezzanines, ramps), everything else is a candidate staircase: a connected set of treads and
small landings. A staircase is accepted where it joins two levels a flight's rise apart and rises in steps
(riser edges between its cells), whatever its heading or turn: straight, dog-leg, L, U, winders, spirals.

All grids are indexed ``[i, j]`` (axis 0 = x, axis 1 = y) in deepest-level cells of the band.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

#: offsets to the cells within two of a cell (each unordered pair once): a sparse scan leaves about every
#: other cell of a tread without a surface leaf, so cells one apart still belong to one surface
REACH = 2
PAIR_OFFSETS: tuple[tuple[int, int], ...] = tuple(
    (di, dj) for di in range(0, REACH + 1) for dj in range(-REACH, REACH + 1) if di > 0 or dj > 0)


def open_above(ijk: np.ndarray, candidates: np.ndarray, clear_cells: int) -> np.ndarray:
    """Which candidate leaves have ``clear_cells`` empty cells straight above them (a surface one stands on).

    Parameters
    ----------
    ijk : (n, 3) integer array
        Cell coordinates of every occupied leaf.
    candidates : (n,) bool array
        Leaves to test.
    clear_cells : int
        Empty cells needed above.

    Returns
    -------
    (n,) bool array

    Examples
    --------
    >>> ijk = np.array([[0, 0, 0], [0, 0, 2], [1, 0, 0]])
    >>> open_above(ijk, np.ones(3, bool), 2).tolist()
    [False, True, True]
    """
    ijk = np.asarray(ijk, dtype=np.int64)
    lo = ijk.min(axis=0)
    span = ijk.max(axis=0) - lo + 1
    nz = int(span[2]) + clear_cells + 1
    rel = ijk - lo
    key = (rel[:, 0] * span[1] + rel[:, 1]) * nz + rel[:, 2]
    occupied = np.sort(key)
    out = np.asarray(candidates, dtype=bool).copy()
    idx = np.flatnonzero(out)
    for d in range(1, clear_cells + 1):
        q = key[idx] + d
        pos = np.minimum(np.searchsorted(occupied, q), occupied.size - 1)
        hit = occupied[pos] == q
        idx = idx[~hit]
    out[:] = False
    out[idx] = True
    return out


def cell_pairs(height_m: np.ndarray, max_step_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells within ``REACH`` of each other that both have a height and differ by at most ``max_step_m``.

    Returns
    -------
    a, b : (p,) int64 arrays
        Flat indices of the two cells of each pair.
    dz : (p,) float64 array
        ``height[b] - height[a]`` [m].
    """
    nx, ny = height_m.shape
    flat = np.arange(nx * ny).reshape(nx, ny)
    a_all, b_all = [], []
    for di, dj in PAIR_OFFSETS:
        i0, i1 = 0, nx - di
        j0, j1 = max(0, -dj), ny - max(0, dj)
        a_all.append(flat[i0:i1, j0:j1].ravel())
        b_all.append(flat[i0 + di:i1 + di, j0 + dj:j1 + dj].ravel())
    a, b = np.concatenate(a_all), np.concatenate(b_all)
    h = height_m.ravel()
    with np.errstate(invalid="ignore"):
        dz = h[b] - h[a]
        ok = np.abs(dz) <= max_step_m
    return a[ok], b[ok], dz[ok]


def components(n_cells: int, a: np.ndarray, b: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Connected-component label of every cell over the pairs ``(a, b)``; -1 for cells not in ``keep``.

    Examples
    --------
    >>> components(4, np.array([0, 2]), np.array([1, 3]), np.array([True, True, True, False])).tolist()
    [0, 0, 1, -1]
    """
    use = keep[a] & keep[b]
    graph = coo_matrix((np.ones(int(use.sum()), np.int8), (a[use], b[use])), shape=(n_cells, n_cells))
    _, labels = connected_components(graph, directed=False)
    out = np.full(n_cells, -1, dtype=np.int64)
    cells = np.flatnonzero(keep)
    _, dense = np.unique(labels[cells], return_inverse=True)
    out[cells] = dense
    return out


@dataclass(frozen=True)
class Staircase:
    """One accepted staircase of a band, in band-grid terms."""

    cells: np.ndarray
    """(nx, ny) bool: the cells of its treads and landings."""
    bottom_z_m: float
    top_z_m: float
    riser_m: float
    n_risers: int
    flat: np.ndarray
    """(nx, ny) bool: its flat cells of landings larger than a tread."""


@dataclass(frozen=True)
class Levels:
    """Height grids of the levels a staircase may join in one band (NaN where a level has no surface)."""

    floor_m: np.ndarray
    """Band floor surface per column."""
    top_m: np.ndarray
    """Surface at the next floor per column."""


def find_staircases(height_m: np.ndarray, levels: Levels, *, leaf_size_m: float, max_step_m: float,
                    flat_tolerance_m: float, min_riser_m: float, min_steps: int,
                    max_landing_cells: float, min_riser_length_m: float) -> tuple[list[Staircase], np.ndarray]:
    """Staircases of one band from its height map.

    Parameters
    ----------
    height_m : (nx, ny) float array
        Lowest walking surface above the band floor per column [m], NaN without.
    levels : Levels
        The band floor and the next floor.
    leaf_size_m : float
        Cell edge [m].
    max_step_m : float
        Largest height difference of neighbouring cells on one walking surface (the largest riser) [m].
    flat_tolerance_m : float
        Largest height difference of neighbouring cells of one tread or landing [m].
    min_riser_m : float
        Smallest riser [m]; a staircase joins levels at least ``min_steps`` of them apart.
    min_steps : int
        Fewest risers of a staircase.
    max_landing_cells : float
        Flat areas of more cells are levels (floors, mezzanines, ramps), not landings.
    min_riser_length_m : float
        Least total length of riser edges between a staircase's cells and onto its levels [m].

    Returns
    -------
    staircases : list of Staircase
    labels : (nx, ny) int32
        Candidate label per cell (0 none), for inspection.
    """
    shape = height_m.shape
    n = shape[0] * shape[1]
    h = height_m.ravel()
    known = np.isfinite(h)
    a, b, dz = cell_pairs(height_m, max_step_m)
    # flat cells: every joined neighbour within the flat tolerance, and at least two of them
    steep = np.abs(dz) > flat_tolerance_m
    bad = np.bincount(a[steep], minlength=n) + np.bincount(b[steep], minlength=n)
    degree = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    flat = known & (bad == 0) & (degree >= 2)
    gentle = ~steep
    flat_label = components(n, a[gentle], b[gentle], flat)
    flat_size = np.bincount(flat_label[flat_label >= 0])
    level_cell = np.zeros(n, dtype=bool)
    big = np.flatnonzero(flat_size > max_landing_cells)
    if big.size:
        level_cell = np.isin(flat_label, big)
        # the rim of a level (a cell with one neighbour off it) belongs to it where it is at its height
        grown = ndimage.binary_dilation(level_cell.reshape(shape)).ravel() & known & ~level_cell
        near = np.zeros(n)
        on_level = level_cell[a] & grown[b] & ~steep
        np.add.at(near, b[on_level], 1)
        on_level = level_cell[b] & grown[a] & ~steep
        np.add.at(near, a[on_level], 1)
        level_cell |= near > 0
    stair_cell = known & ~level_cell
    label = components(n, a, b, stair_cell)
    n_comp = int(label.max()) + 1
    labels_out = (label + 1).reshape(shape).astype(np.int32)
    if n_comp == 0:
        return [], labels_out
    # heights of every level per cell: the band floor, the next floor, the large flat areas
    level_h = [levels.floor_m.ravel(), levels.top_m.ravel(), np.where(level_cell, h, np.nan)]
    lo = np.full(n_comp, np.inf)
    hi = np.full(n_comp, -np.inf)
    riser_edges = np.zeros(n_comp)
    inside = (label[a] >= 0) & (label[a] == label[b])
    jump = inside & steep
    np.add.at(riser_edges, label[a[jump]], 1)
    jumps_dz = np.abs(dz[jump])
    jumps_comp = label[a[jump]]
    # touches: a staircase cell next to (or above) a level cell within a riser of it
    nx, ny = shape
    flat_idx = np.arange(n).reshape(shape)
    for di in range(-REACH, REACH + 1):
        for dj in range(-REACH, REACH + 1):
            src = flat_idx[max(0, -di):nx - max(0, di), max(0, -dj):ny - max(0, dj)].ravel()
            dst = flat_idx[max(0, di):nx + min(0, di), max(0, dj):ny + min(0, dj)].ravel()
            comp = label[src]
            use = comp >= 0
            src, dst, comp = src[use], dst[use], comp[use]
            for lh in level_h:
                with np.errstate(invalid="ignore"):
                    d = h[src] - lh[dst]
                    touch = np.abs(d) <= max_step_m
                z = lh[dst][touch]
                np.minimum.at(lo, comp[touch], z)
                np.maximum.at(hi, comp[touch], z)
                edge = touch & (np.abs(d) > flat_tolerance_m) & ((di, dj) != (0, 0))
                np.add.at(riser_edges, comp[edge], 1)
    size = np.bincount(label[label >= 0], minlength=n_comp)
    mine_cells = label >= 0
    z_min = np.full(n_comp, np.inf)
    z_max = np.full(n_comp, -np.inf)
    np.minimum.at(z_min, label[mine_cells], h[mine_cells])
    np.maximum.at(z_max, label[mine_cells], h[mine_cells])
    touched = np.isfinite(lo)
    # a staircase seen in part (a gap at a winder's corner, an end beyond the scan) still rises from the
    # level it joins through its own treads
    lo = np.where(touched, np.minimum(lo, z_min), np.inf)
    hi = np.where(touched, np.maximum(hi, z_max), -np.inf)
    rise = hi - lo
    ok = (np.isfinite(rise) & (rise >= min_steps * min_riser_m - flat_tolerance_m)
          & (riser_edges * leaf_size_m >= min_riser_length_m) & (size >= min_steps))
    out: list[Staircase] = []
    flat_grid = flat.reshape(shape)
    for c in np.flatnonzero(ok):
        mine = jumps_dz[jumps_comp == c]
        step = float(np.median(mine[mine >= min_riser_m * 0.75])) if (mine >= min_riser_m * 0.75).any() else 0.0
        n_risers = max(int(round(rise[c] / step)) if step > 0 else min_steps, min_steps)
        cells = (label == c).reshape(shape)
        out.append(Staircase(cells=cells, bottom_z_m=float(lo[c]), top_z_m=float(hi[c]),
                             riser_m=float(rise[c] / n_risers), n_risers=n_risers, flat=cells & flat_grid))
    return out, labels_out

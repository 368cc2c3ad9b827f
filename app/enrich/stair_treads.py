"""Stair evidence from the sequence of treads: walking surfaces between two levels that rise in risers.

A walking surface is a leaf with open space straight above it (a tread, a landing, a floor, a table top);
its height is the mean height of its points, finer than the leaf. Surfaces in nearby columns whose heights
differ by at most a riser are joined, in 3D, so stacked flights and storeys the storey stage missed stay
apart. Sheets (surfaces joined without a riser) larger than a landing, and those at a storey's floor, are
levels (floors, mezzanines, ramps with the floors at their ends); everything else is a candidate
staircase: a connected set of treads and small landings. It is
accepted where it rises at least ``min_steps`` risers from a level it joins, in steps (riser edges between
its surfaces), whatever its heading or turn: straight, dog-leg, L, U, winders, spirals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from app.arrays import column_bounds, unique_ints_inverse
from app.frame import cells_covering, length_of_cells

#: surfaces up to this many cells apart in plan are neighbours: a sparse scan leaves about every other
#: cell of a tread without a surface leaf, so cells one apart still belong to one surface
REACH = 2
#: plan offsets of neighbours, each unordered pair of columns once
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
    lo, high = column_bounds(ijk)
    span = high - lo + 1
    nz = int(span[2]) + clear_cells + 1
    rel = ijk - lo
    key = (rel[:, 0] * span[1] + rel[:, 1]) * nz + rel[:, 2]
    occupied = np.sort(key)
    idx = np.flatnonzero(np.asarray(candidates, dtype=bool))
    # a column's keys run up without a gap to the next column (``nz`` leaves room for the clearance), so the
    # next occupied key above a leaf tells whether any of its ``clear_cells`` cells above is occupied
    pos = np.searchsorted(occupied, key[idx], side="right")
    above = occupied[np.minimum(pos, occupied.size - 1)]
    idx = idx[(pos == occupied.size) | (above > key[idx] + clear_cells)]
    out = np.zeros(ijk.shape[0], dtype=bool)
    out[idx] = True
    return out


def filled_below(ijk: np.ndarray, candidates: np.ndarray, first_cells: int, last_cells: int) -> np.ndarray:
    """Occupied share of the cells ``first_cells`` .. ``last_cells`` straight below each candidate leaf.

    A leaf of a wall has the wall below it; a tread has its structure, then the open space under the flight
    or the floor beside it.

    Parameters
    ----------
    ijk : (n, 3) integer array
        Cell coordinates of every occupied leaf (one leaf per cell).
    candidates : (n,) bool array
        Leaves to measure.
    first_cells, last_cells : int
        Nearest and farthest cell below a leaf that count.

    Returns
    -------
    (n,) float array, 0 for leaves not in ``candidates``.

    Examples
    --------
    >>> ijk = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3], [1, 0, 3]])
    >>> filled_below(ijk, np.array([False, False, False, True, True]), 1, 3).tolist()
    [0.0, 0.0, 0.0, 1.0, 0.0]
    """
    ijk = np.asarray(ijk, dtype=np.int64)
    low, high = column_bounds(ijk)
    lo = low - np.array([0, 0, last_cells])
    span = high - lo + 1
    rel = ijk - lo
    key = (rel[:, 0] * span[1] + rel[:, 1]) * span[2] + rel[:, 2]
    occupied = np.sort(key)
    idx = np.flatnonzero(np.asarray(candidates, dtype=bool))
    # the cells below a leaf are one run of keys of its column (``lo`` leaves room below the lowest leaf)
    hits = (np.searchsorted(occupied, key[idx] - first_cells, side="right")
            - np.searchsorted(occupied, key[idx] - last_cells, side="left"))
    out = np.zeros(ijk.shape[0])
    out[idx] = hits / max(last_cells - first_cells + 1, 1)
    return out


def surface_pairs(ijk: np.ndarray, z_m: np.ndarray, *, max_step_m: float,
                  leaf_size_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of surfaces within ``REACH`` columns of each other whose heights differ by at most a step.

    Parameters
    ----------
    ijk : (m, 3) integer array
        Cells of the surface leaves (at most one per cell).
    z_m : (m,) float array
        Their heights [m].
    max_step_m : float
        Largest height difference of a pair [m].
    leaf_size_m : float

    Returns
    -------
    a, b : (p,) int64 arrays
        Indices of the two surfaces of each pair.
    dz : (p,) float64 array
        ``z[b] - z[a]`` [m].

    Examples
    --------
    >>> ijk = np.array([[0, 0, 0], [1, 0, 1], [5, 0, 0]])
    >>> a, b, dz = surface_pairs(ijk, np.array([0.0, 0.2, 0.0]), max_step_m=0.25, leaf_size_m=0.15)
    >>> a.tolist(), b.tolist(), np.round(dz, 2).tolist()
    ([0], [1], [0.2])
    """
    ijk = np.asarray(ijk, dtype=np.int64)
    if ijk.shape[0] == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    k_reach = cells_covering(max_step_m, leaf_size_m) + 1
    low, high = column_bounds(ijk)
    lo = low - np.array([0, REACH, k_reach])
    span = high - lo + 1 + np.array([REACH, REACH, k_reach])
    rel = ijk - lo
    key = (rel[:, 0] * span[1] + rel[:, 1]) * span[2] + rel[:, 2]
    order = np.argsort(key)
    sorted_key = key[order]
    a_all, b_all = [], []
    for di, dj in PAIR_OFFSETS:
        # the cells of the neighbouring column within ``k_reach`` in height are one run of keys
        centre = sorted_key + (di * span[1] + dj) * span[2]
        start = np.searchsorted(sorted_key, centre - k_reach, side="left")
        stop = np.searchsorted(sorted_key, centre + k_reach, side="right")
        a_sorted, b_sorted = expand_ranges(start, stop)
        a_all.append(order[a_sorted])
        b_all.append(order[b_sorted])
    a, b = np.concatenate(a_all), np.concatenate(b_all)
    dz = z_m[b] - z_m[a]
    ok = np.abs(dz) <= max_step_m
    return a[ok], b[ok], dz[ok]


def expand_ranges(start: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``(row, k)`` with ``start[row] <= k < stop[row]``, rows ascending, ``k`` ascending in a row.

    Parameters
    ----------
    start, stop : (r,) int64 arrays
        Half-open range of each row.

    Returns
    -------
    row, k : (sum(stop - start),) int64 arrays

    Examples
    --------
    >>> row, k = expand_ranges(np.array([0, 5, 2]), np.array([2, 5, 3]))
    >>> row.tolist(), k.tolist()
    ([0, 0, 2], [0, 1, 2])
    """
    length = np.maximum(stop - start, 0)
    row = np.repeat(np.arange(start.size, dtype=np.int64), length)
    first = np.cumsum(length) - length  # where each row's run begins in the output
    k = np.arange(row.size, dtype=np.int64) - first[row] + start[row]
    return row, k


def components(n: int, a: np.ndarray, b: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Connected-component label of every node over the pairs ``(a, b)``; -1 for nodes not in ``keep``.

    Examples
    --------
    >>> components(4, np.array([0, 2]), np.array([1, 3]), np.array([True, True, True, False])).tolist()
    [0, 0, 1, -1]
    """
    use = keep[a] & keep[b]
    graph = coo_matrix((np.ones(int(use.sum()), np.int8), (a[use], b[use])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    out = np.full(n, -1, dtype=np.int64)
    nodes = np.flatnonzero(keep)
    if nodes.size:
        _, dense = unique_ints_inverse(labels[nodes])
        out[nodes] = dense
    return out


@dataclass(frozen=True)
class Staircase:
    """One accepted staircase: its surfaces and the levels it joins."""

    nodes: np.ndarray
    """Indices into the surfaces of its treads and landings."""
    bottom_z_m: float
    top_z_m: float
    riser_m: float
    n_risers: int


@dataclass(frozen=True)
class StaircaseRules:
    """What makes walking surfaces a staircase (:func:`find_staircases`), in metres and surface counts."""

    leaf_size_m: float
    """Cell edge [m]."""
    max_step_m: float
    """Largest height difference of neighbouring surfaces of one walking surface (the largest riser) [m]."""
    flat_tolerance_m: float
    """Largest height difference of neighbouring surfaces of one sheet (tread, landing, floor) [m]."""
    level_tolerance_m: float
    """A sheet this close to a storey floor (its mean height) is that floor [m]."""
    min_riser_m: float
    """Smallest riser [m]; a staircase rises at least ``min_steps`` of them."""
    min_steps: int
    """Fewest risers of a staircase."""
    max_landing_cells: float
    """Sheets of more surfaces are levels (floors, mezzanines, ramps), not landings."""
    min_riser_length_m: float
    """Least total length of riser edges of a staircase, onto its levels included [m]."""
    riser_floor_m: float
    """A height change between neighbouring surfaces at least this large is a whole riser [m]."""
    min_riser_share: float
    """Least share of whole risers among a staircase's height changes between neighbouring surfaces."""
    min_partial_rise_m: float = 0.0
    """Least rise of a staircase that joins a level at one end only [m]."""
    min_surfaces: float = 0.0
    """Fewest surfaces of a staircase (its smallest treads, half seen)."""


@dataclass(frozen=True)
class _Neighbours:
    """Pairs of neighbouring surfaces (:func:`surface_pairs`); ``steep`` where they differ by more than a
    sheet does."""

    a: np.ndarray
    b: np.ndarray
    dz: np.ndarray
    steep: np.ndarray


@dataclass(frozen=True)
class _Candidates:
    """Connected sets of non-level surfaces (candidate staircases) and what decides on each of them."""

    label: np.ndarray
    """(m,) int64, candidate of each surface, -1 for levels."""
    lo: np.ndarray
    """(c,) lowest of the levels a candidate joins and its own surfaces [m]; inf where it joins none."""
    hi: np.ndarray
    """(c,) highest of the same [m]; -inf where it joins none."""
    joins: np.ndarray
    """(c,) bool, joins two levels a flight apart, or one level with a partial rise through its treads."""
    riser_edges: np.ndarray
    """(c,) count of steep pairs inside it or onto a level."""
    whole_share: np.ndarray
    """(c,) share of whole risers among its steep inner pairs."""
    count: np.ndarray
    """(c,) its surfaces."""


def find_staircases(ijk: np.ndarray, z_m: np.ndarray, floor_z_m: np.ndarray, rules: StaircaseRules, *,
                    fixed_level: np.ndarray | None = None) -> tuple[list[Staircase], np.ndarray]:
    """Staircases among the walking surfaces.

    Parameters
    ----------
    ijk : (m, 3) integer array
        Cells of the walking surfaces.
    z_m : (m,) float array
        Their heights [m].
    floor_z_m : (s,) float array
        Floor heights of the real storeys: a flat area there is a level, however small [m].
    rules : StaircaseRules
    fixed_level : (m,) bool array, optional
        Surfaces that are levels whatever their sheet (floors an earlier stage found).

    Returns
    -------
    staircases : list of Staircase
    level : (m,) bool
        Surfaces that are levels.
    """
    m = z_m.shape[0]
    a, b, dz = surface_pairs(ijk, z_m, max_step_m=rules.max_step_m, leaf_size_m=rules.leaf_size_m)
    pairs = _Neighbours(a, b, dz, np.abs(dz) > rules.flat_tolerance_m)
    # sheets: surfaces joined without a riser (a tread, a landing, a floor, a ramp with the floors at its
    # ends); a sheet larger than a landing, or one at a storey's floor, is a level
    gentle = ~pairs.steep
    sheet = components(m, a[gentle], b[gentle], np.ones(m, dtype=bool))
    level = level_surfaces(z_m, sheet, floor_z_m, rules)
    if fixed_level is not None:
        level |= fixed_level
    candidates = _measure_candidates(z_m, level, pairs, rules)
    if candidates is None:
        return [], level
    return _accepted(z_m, candidates, rules), level


def level_surfaces(z_m: np.ndarray, sheet: np.ndarray, floor_z_m: np.ndarray,
                   rules: StaircaseRules) -> np.ndarray:
    """Which surfaces are levels: those of sheets larger than a landing or at a storey's floor.

    A flat level keeps only the surfaces at its height: the edge of a tread that a leaf across the top riser
    joined to the floor stays a tread; a sloped level (a ramp) keeps all of its surfaces.

    Parameters
    ----------
    z_m : (m,) float array
        Heights of the surfaces [m].
    sheet : (m,) int64 array
        Sheet of each surface (0 .. s - 1, every surface in one).
    floor_z_m : (f,) float array
        Floor heights of the real storeys [m].
    rules : StaircaseRules

    Returns
    -------
    (m,) bool array
    """
    n_sheet = int(sheet.max()) + 1
    size = np.bincount(sheet, minlength=n_sheet)
    order = np.lexsort((z_m, sheet))
    starts = np.concatenate([[0], np.cumsum(size)[:-1]])

    def quantile(q: float) -> np.ndarray:
        return z_m[order[starts + np.minimum((q * size).astype(np.int64), size - 1)]]

    median_z, spread = quantile(0.5), quantile(0.75) - quantile(0.25)
    floors = np.asarray(floor_z_m, dtype=np.float64)
    tol = rules.level_tolerance_m
    at_floor = ((np.abs(median_z[:, None] - floors[None, :]) <= tol).any(axis=1)
                if floors.size else np.zeros(n_sheet, dtype=bool))
    is_level = (size > rules.max_landing_cells) | (at_floor & (size >= 2 * rules.min_steps))
    flat_sheet = spread <= tol
    return is_level[sheet] & (~flat_sheet[sheet] | (np.abs(z_m - median_z[sheet]) <= tol))


def _measure_candidates(z_m: np.ndarray, level: np.ndarray, pairs: _Neighbours,
                        rules: StaircaseRules) -> _Candidates | None:
    """The candidate staircases (connected non-level surfaces) and their evidence; None without any."""
    a, b, steep = pairs.a, pairs.b, pairs.steep
    stair = ~level
    label = components(z_m.shape[0], a, b, stair)
    n_comp = int(label.max()) + 1
    if n_comp == 0:
        return None
    lo = np.full(n_comp, np.inf)
    hi = np.full(n_comp, -np.inf)
    riser_edges = np.zeros(n_comp)
    inside = stair[a] & stair[b]
    np.add.at(riser_edges, label[a[inside & steep]], 1)
    for s, t in ((a, b), (b, a)):  # a staircase surface next to a level within a step of it
        touch = stair[s] & level[t]
        np.minimum.at(lo, label[s[touch]], z_m[t[touch]])
        np.maximum.at(hi, label[s[touch]], z_m[t[touch]])
        np.add.at(riser_edges, label[s[touch & steep]], 1)
    mine = label >= 0
    z_min = np.full(n_comp, np.inf)
    z_max = np.full(n_comp, -np.inf)
    np.minimum.at(z_min, label[mine], z_m[mine])
    np.maximum.at(z_max, label[mine], z_m[mine])
    touched = np.isfinite(lo)
    # a staircase seen in part (a gap at a winder's corner, an end beyond the scan) still rises from the
    # level it joins through its own treads
    # it joins two levels a flight apart, or rises through its own treads at least ``min_partial_rise_m``
    # from the one level it joins (furniture and clutter beside a floor rise less)
    both = touched & (hi - lo >= _least_rise_m(rules))
    lo = np.where(touched, np.minimum(lo, z_min), np.inf)
    hi = np.where(touched, np.maximum(hi, z_max), -np.inf)
    joins = both | (touched & (hi - lo >= rules.min_partial_rise_m))
    # steps, not a slope: most height changes between a staircase's surfaces are whole risers (a sloped
    # ceiling or roof seen as a surface changes height by a fraction of a riser from cell to cell)
    jump_comp = label[a[inside & steep]]
    whole = np.abs(pairs.dz[inside & steep]) >= rules.riser_floor_m
    share = (np.bincount(jump_comp[whole], minlength=n_comp)
             / np.maximum(np.bincount(jump_comp, minlength=n_comp), 1))
    return _Candidates(label=label, lo=lo, hi=hi, joins=joins, riser_edges=riser_edges, whole_share=share,
                       count=np.bincount(label[mine], minlength=n_comp))


def _least_rise_m(rules: StaircaseRules) -> float:
    """The least rise of a staircase: ``min_steps`` of the smallest riser, less a sheet's tolerance [m]."""
    return rules.min_steps * rules.min_riser_m - rules.flat_tolerance_m


def _accepted(z_m: np.ndarray, candidates: _Candidates, rules: StaircaseRules) -> list[Staircase]:
    """The candidates that rise in whole risers from the levels they join, with their riser counts."""
    rise = candidates.hi - candidates.lo
    ok = (candidates.joins & (rise >= _least_rise_m(rules))
          & (candidates.whole_share >= rules.min_riser_share)
          & (length_of_cells(candidates.riser_edges, rules.leaf_size_m) >= rules.min_riser_length_m)
          & (candidates.count >= max(rules.min_surfaces, rules.min_steps)))
    out: list[Staircase] = []
    for c in np.flatnonzero(ok):
        nodes = np.flatnonzero(candidates.label == c)
        lo = candidates.lo[c]
        n_risers = riser_count(z_m[nodes] - lo, float(rise[c]), min_riser_m=rules.riser_floor_m,
                               max_riser_m=rules.max_step_m, min_steps=rules.min_steps)
        out.append(Staircase(nodes=nodes, bottom_z_m=float(lo), top_z_m=float(candidates.hi[c]),
                             riser_m=float(rise[c] / n_risers), n_risers=n_risers))
    return out


def riser_count(height_m: np.ndarray, rise_m: float, *, min_riser_m: float, max_riser_m: float,
                min_steps: int) -> int:
    """Number of risers that puts the tread heights of a staircase best on a regular grid of steps.

    Every count whose riser lies within the limits is tried; the winner has the smallest median distance of
    the heights (above the bottom level) to a whole number of risers, in risers (a leaf across a nosing
    lies between two steps, which the median ignores).

    Parameters
    ----------
    height_m : (m,) float array
        Heights of the staircase's surfaces above its bottom level [m].
    rise_m : float
        Height from the bottom to the top level [m].
    min_riser_m, max_riser_m : float
        Riser limits [m].
    min_steps : int
        Fewest risers.

    Returns
    -------
    int

    Examples
    --------
    >>> riser_count(np.array([0.175, 0.35, 0.525, 0.7, 0.875, 1.05]), 1.575, min_riser_m=0.11,
    ...             max_riser_m=0.23, min_steps=3)
    9
    """
    lo = max(min_steps, int(np.ceil(rise_m / max_riser_m)))
    hi = max(lo, int(np.floor(rise_m / min_riser_m)))
    counts = np.arange(lo, hi + 1)
    steps = height_m[None, :] / (rise_m / counts[:, None])
    error = np.median(np.abs(steps - np.round(steps)), axis=1)
    return int(counts[int(np.argmin(error))])

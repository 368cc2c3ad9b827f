"""Storeys, floors and ceilings from the z histogram of full leaves (thesis 3.2.1 and 4.3.1).

1. Histogram of full leaves per deepest-level z row (leaf-size bins), one empty bin padded at both ends so
   the lowest floor and the top ceiling count as peaks; ``scipy.signal.find_peaks`` above a percentile of
   the non-empty bins gives the horizontal levels of the building.
2. Each level is judged by its non-wall leaves per xy column (``column_size_m``): *walkable* where no
   occupied leaf lies within ``min_headroom_m`` above it but something (a ceiling) lies above at all;
   *ceiling-like* where the mirror image holds below it. Slab undersides, roofs and dropped ceilings have
   occupied space (or nothing) right above them, so they never become walkable area.
3. Floors: with a trajectory, levels the scanner was carried ``trajectory_height_min_m ..
   trajectory_height_max_m`` above (the next surface below each trajectory sample is what it walked on);
   without one, levels with ``min_floor_area_m2`` of walkable area. Bottom-up, a floor at least
   ``min_storey_height_m`` above the previous storey with at least ``min_storey_area_fraction`` of the
   largest floor area starts a storey; table tops fail the height rule and dropped ceilings the headroom.
4. Landings are too small to rise above the all-leaf threshold (walls add a constant background to every
   bin), so they are searched in the histogram of non-wall leaves between storeys; they keep the number of
   the storey below.
5. Ceilings: levels with ``min_ceiling_area_m2`` of ceiling-like area that are not floors. Levels of the
   non-wall histogram that stand out from their surroundings (peak prominence) by ``min_ceiling_area_m2`` are
   candidates too: in a building of many storeys the floors and slab undersides alone fill more than the top
   5 % of the bins, and the dropped ceilings of a few rooms stay under the all-leaf threshold.
6. Labels: a leaf of a floor (ceiling) level is floor (ceiling) where its own column is free for
   ``surface_clearance_m`` above (below) it, which leaves out wall feet, furniture legs and the first riser.
   Orientation is not required there: on sparse, noisy scans a third of the floor leaves get tilted normals.
   Every leaf from a storey's slab underside up to the next storey's slab underside belongs to that storey.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.signal import find_peaks

from app.config import StoreyConfig
from app.enrich.columns import VerticalIndex, level_band
from app.enrich.normals import ORIENT_VERTICAL
from app.errors import InvalidPointCloud, InvalidTrajectory
from app.octree.types import OctreeFrame


@dataclass(frozen=True)
class ZHistogram:
    """The full-leaf z histogram the storeys were read from (for plots and reports)."""

    bin_z_m: np.ndarray
    """(b,) float64, local-frame z of each bin centre [m]."""
    counts: np.ndarray
    """(b,) int64, full leaves per bin."""
    peak_bins: np.ndarray
    """(p,) int64, indices of the peaks found (after merging peaks of one band)."""
    threshold: float
    """Minimum peak height used [leaves]."""


@dataclass(frozen=True)
class Storey:
    """One storey or landing."""

    number: int
    """Bottom-up from 0; a landing has the number of the storey below it."""
    floor_z_m: float
    """Local-frame z of the walking surface [m]."""
    ceiling_z_m: float
    """Local-frame z of the first ceiling at least ``min_headroom_m`` above the floor, else the top of the
    data [m]."""
    landing: bool
    """An intermediate platform between flights, not a storey of its own."""
    area_m2: float
    """Walkable floor area (floor columns with free headroom) [m²]."""


@dataclass(frozen=True)
class StoreyResult:
    storeys: tuple[Storey, ...]
    """Bottom-up, landings included."""
    leaf_storey: np.ndarray
    """(n,) int16, storey number of each full leaf, -1 below the lowest storey."""
    is_floor: np.ndarray
    """(n,) bool, horizontal leaves of a storey floor or a landing."""
    is_ceiling: np.ndarray
    """(n,) bool, horizontal leaves of a slab underside or dropped ceiling."""
    histogram: ZHistogram


@dataclass(frozen=True)
class _Level:
    """A candidate horizontal level: a band of z rows and what its leaves say about it."""

    peak: int
    lo: int
    hi: int
    z_m: float
    walkable_m2: float
    ceiling_m2: float
    below_only_m2: float
    nothing_below_m2: float
    votes: int


class _LevelJudge:
    """Measures candidate levels of one building: areas on coarse columns, surface z, trajectory votes."""

    def __init__(self, ijk: np.ndarray, orientation: np.ndarray, frame: OctreeFrame,
                 trajectory_local: np.ndarray | None, cfg: StoreyConfig) -> None:
        leaf = frame.leaf_size_m
        self.fine = VerticalIndex(ijk)
        column_cells = max(2, round(cfg.column_size_m / leaf))
        self.coarse = VerticalIndex(ijk, column_cells)
        self.column_m2 = (column_cells * leaf) ** 2
        self.leaf_m2 = leaf**2
        self.surface = orientation != ORIENT_VERTICAL
        self.counts = np.bincount(self.fine.kb, minlength=self.fine.nk)
        self.surface_counts = np.bincount(self.fine.kb[self.surface], minlength=self.fine.nk)
        self.bin_z = frame.origin[2] + (self.fine.k0 + 0.5 + np.arange(self.fine.nk)) * leaf
        self.top_z = float(self.bin_z[-1] + 0.5 * leaf)
        self.skip_rows = max(1, round(cfg.floor_tolerance_m / leaf))
        self.headroom_rows = int(np.ceil(cfg.min_headroom_m / leaf))
        self.slab_rows = int(np.ceil(cfg.max_slab_thickness_m / leaf))
        self.clearance_rows = int(np.ceil(cfg.surface_clearance_m / leaf))
        self.max_overlap = cfg.max_storey_overlap
        self.votes = np.zeros(self.fine.nk, np.int64)
        self.footprints: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        """Peak row -> sorted coarse column ids of the level's walkable area and of all its surface leaves."""
        if trajectory_local is not None:
            self.votes = _trajectory_votes(self.coarse, np.asarray(trajectory_local, np.float64), frame,
                                           self.bin_z, cfg)
            if not self.votes.any():
                low, high = cfg.trajectory_height_min_m, cfg.trajectory_height_max_m
                raise InvalidTrajectory(
                    f"no trajectory sample lies {low}..{high} m above a scanned surface; check that the "
                    "trajectory is in the point cloud's coordinate system, or process without it")

    def levels(self, counts: np.ndarray, peaks: np.ndarray) -> list[_Level]:
        """The levels of ``peaks`` in ``counts``; a lower peak inside a taller one's band is dropped."""
        bands: list[tuple[int, int, int]] = []
        for peak in sorted(peaks.tolist(), key=lambda p: -counts[p]):
            if not any(lo <= peak <= hi for _, lo, hi in bands):
                bands.append((peak, *level_band(counts, peak, self.skip_rows)))
        return [self._level(*band) for band in sorted(bands)]

    def _level(self, peak: int, lo: int, hi: int) -> _Level:
        # free above on single-leaf columns (between furniture legs), and on 2 x 2-leaf columns for a slab's
        # thickness: a sparse scan leaves a fifth of the single leaves of a floor empty, and a slab underside
        # seen through such a hole would have free headroom above it
        leaves, up, down = self.fine.band_gaps(lo, hi, self.surface, self.skip_rows)
        _, coarse_up, _ = self.coarse.band_gaps(lo, hi, self.surface, self.skip_rows)
        walk = (up >= self.headroom_rows) & (coarse_up >= self.slab_rows)
        walkable_cols = np.unique(self.coarse.col[leaves[walk]])
        self.footprints[peak] = (walkable_cols, np.unique(self.coarse.col[leaves]))
        seen_below = leaves[down >= self.headroom_rows]
        ceiling_m2 = np.unique(self.fine.col[seen_below]).size * self.leaf_m2
        nothing_below_m2 = np.unique(self.fine.col[leaves[down < 0]]).size * self.leaf_m2
        # a thin slab seen from both sides in one band is free above and below; only columns free below
        # and not above are seen from below alone
        below_only_m2 = np.setdiff1d(self.coarse.col[seen_below], walkable_cols).size * self.column_m2
        # centroid of the band: under symmetric noise the surface itself, to a fraction of a leaf
        weights = self.surface_counts[lo : hi + 1]
        z_m = np.average(self.bin_z[lo : hi + 1], weights=weights) if weights.any() else self.bin_z[peak]
        votes = int(self.votes[max(lo - 1, 0) : hi + 2].sum())
        return _Level(peak, lo, hi, float(z_m), walkable_cols.size * self.column_m2, ceiling_m2,
                      below_only_m2, nothing_below_m2, votes)

    def share_votes(self, levels: list[_Level]) -> list[_Level]:
        """``levels`` with each row's trajectory votes given to the nearest peak whose reach (band, one row
        below, two above: the surface noise a scanner sees first) holds the row, so the bands of a slab's
        top and underside, a leaf apart, do not both count the votes of the floor."""
        if not levels:
            return levels
        rows = np.arange(self.fine.nk)
        distance = np.stack([np.where((rows >= lv.lo - 1) & (rows <= lv.hi + 2), np.abs(rows - lv.peak), np.inf)
                             for lv in levels])
        owner = np.argmin(distance, axis=0)
        reached = np.isfinite(distance.min(axis=0))
        votes = np.bincount(owner[reached], weights=self.votes[reached], minlength=len(levels))
        return [dataclasses.replace(lv, votes=int(v)) for lv, v in zip(levels, votes, strict=True)]

    def free_area_m2(self, level: _Level, others: list[_Level]) -> float:
        """Walkable area of ``level`` in its connected regions (8-connected coarse columns) of which at most
        ``max_storey_overlap`` lies within one column of a surface leaf of any of ``others``.

        A floor is scanned round the legs of a table or a sofa on it, and the top and underside of a slab
        lie over each other; nothing is scanned under a dais, and a split level's other half lies beside it.
        """
        mine = self.footprints[level.peak][0]
        if mine.size == 0 or not others:
            return level.walkable_m2
        shape = (int(self.coarse.shape[0]), int(self.coarse.shape[1]))
        walkable = np.zeros(shape[0] * shape[1], bool)
        walkable[mine] = True
        beneath = np.zeros_like(walkable)
        for other in others:
            beneath[self.footprints[other.peak][1]] = True
        beneath = ndimage.binary_dilation(beneath.reshape(shape), np.ones((3, 3), bool)).ravel()
        # a sparse scan leaves single columns of a floor without a surface leaf: closed before measuring
        walkable = ndimage.binary_closing(walkable.reshape(shape), np.ones((3, 3), bool))
        regions, n = ndimage.label(walkable, np.ones((3, 3), bool))
        regions = regions.ravel()
        size = np.bincount(regions, minlength=n + 1)
        over = np.bincount(regions, weights=beneath, minlength=n + 1)
        free = over <= self.max_overlap * size
        free[0] = False
        return float(size[free].sum() * self.column_m2)

    def floor_leaves(self, lv: _Level, clear_rows: int) -> np.ndarray:
        """Leaves of ``lv`` whose own column is free for ``clear_rows`` above the band (or empty above)."""
        leaves, up, _ = self.fine.band_gaps(lv.lo, lv.hi, np.ones_like(self.surface), self.skip_rows)
        return leaves[(up >= clear_rows) | (up < 0)]

    def ceiling_leaves(self, lv: _Level) -> np.ndarray:
        """Leaves of ``lv`` whose own column is free for the surface clearance below the band."""
        leaves, _, down = self.fine.band_gaps(lv.lo, lv.hi, np.ones_like(self.surface), self.skip_rows)
        return leaves[(down >= self.clearance_rows) | (down < 0)]


def detect_storeys(
    ijk: np.ndarray,
    orientation: np.ndarray,
    *,
    frame: OctreeFrame,
    trajectory_local: np.ndarray | None,
    cfg: StoreyConfig,
) -> StoreyResult:
    """Storeys, landings, floor and ceiling leaves of a building.

    Parameters
    ----------
    ijk : (n, 3) int32
        Deepest-level cell coordinates of the full leaves.
    orientation : (n,) int8
        Orientation class per leaf (:mod:`app.enrich.normals`); vertical leaves (walls) do not count towards
        the area of a level.
    frame : OctreeFrame
        Leaf size and origin (for metres).
    trajectory_local : (m, 3) float or None
        Scanner positions in the local frame; ``None`` to judge floors by walkable area alone.
    cfg : StoreyConfig

    Returns
    -------
    StoreyResult
        No storeys (and ``leaf_storey`` all -1) when no level qualifies as a floor.

    Raises
    ------
    InvalidPointCloud
        If there are no leaves or the arrays disagree in length.
    InvalidTrajectory
        If a trajectory is given but none of its samples lies at scanner height above a scanned surface.
    """
    if ijk.ndim != 2 or ijk.shape[1] != 3 or ijk.shape[0] == 0 or orientation.shape != (ijk.shape[0],):
        raise InvalidPointCloud(f"need (n, 3) leaf cells with n >= 1 and (n,) orientations, got {ijk.shape} "
                                f"and {orientation.shape}")
    judge = _LevelJudge(ijk, orientation, frame, trajectory_local, cfg)
    use_votes = trajectory_local is not None
    threshold = float(np.percentile(judge.counts[judge.counts > 0], cfg.peak_percentile))
    # levels: peaks of all leaves above the percentile, and peaks of the non-wall leaves that stand out by a
    # landing's area (a coarse leaf gives so few z bins that the percentile may exceed the lowest floor)
    surface_peaks = _peaks(judge.surface_counts, 0.0, prominence=cfg.min_landing_area_m2 / frame.leaf_size_m**2)
    levels = judge.levels(judge.counts, _peaks(judge.counts, threshold))
    extra = [lv for lv in judge.levels(judge.surface_counts, surface_peaks)
             if not any(o.lo <= lv.peak <= o.hi or lv.lo <= o.peak <= lv.hi for o in levels)]
    voted = judge.share_votes(sorted(levels + extra, key=lambda lv: lv.z_m))
    # a level with more space free below (and not above) than free above is seen from below: a ceiling,
    # whatever the votes of stair treads next to it say (a platform open on both sides may be a floor)
    seen_from_above = [lv for lv in voted if 0 < lv.walkable_m2 >= lv.below_only_m2]
    floors = [lv for lv in seen_from_above if (
        lv.votes >= cfg.min_trajectory_points if use_votes else lv.walkable_m2 >= cfg.min_floor_area_m2)]
    storey_levels = _storey_levels(floors, judge, use_votes, cfg)
    storey_z = [lv.z_m for lv in storey_levels]
    taken = {row for lv in voted for row in range(lv.lo, lv.hi + 1)}
    flat_peaks = _peaks(judge.surface_counts, cfg.min_landing_area_m2 / frame.leaf_size_m**2)
    flat_peaks = flat_peaks[[_between_storeys(judge.bin_z[p], storey_z, cfg) for p in flat_peaks.tolist()]]
    flat = judge.levels(judge.surface_counts, flat_peaks)
    candidates = [lv for lv in seen_from_above if lv not in storey_levels] + [
        lv for lv in flat if taken.isdisjoint(range(lv.lo, lv.hi + 1))]
    landing_levels = sorted({lv for lv in candidates if _between_storeys(lv.z_m, storey_z, cfg)
                             and lv.walkable_m2 >= cfg.min_landing_area_m2
                             and (lv.votes >= cfg.min_trajectory_points or not use_votes)},
                            key=lambda lv: lv.z_m)
    taken = {row for lv in levels for row in range(lv.lo, lv.hi + 1)}
    floor_set = set(storey_levels) | set(landing_levels)
    # The dropped ceilings of a few rooms can stay under the all-leaf threshold of a many-storey building
    # (its floors and slab undersides fill more than the top 5 % of the bins), so surface-leaf peaks that
    # stand out by ``min_ceiling_area_m2`` above their surroundings are candidates too. Prominence, not
    # height: clutter and stray points give every row of a furnished storey a surface background of a few m².
    min_prominence = cfg.min_ceiling_area_m2 / frame.leaf_size_m**2
    dropped_peaks = _peaks(judge.surface_counts, 0.0, prominence=min_prominence)
    dropped = [lv for lv in judge.levels(judge.surface_counts, dropped_peaks)
               if taken.isdisjoint(range(lv.lo, lv.hi + 1))]
    # with no floor in the scan (a capture aimed at the ceiling), a surface with nothing under it is seen
    # from below; in a scan with a floor, that is the floor itself or furniture on its holes
    ceilings = [lv for lv in levels + dropped if lv not in floor_set and (
        lv.ceiling_m2 + (0.0 if storey_levels else lv.nothing_below_m2) >= cfg.min_ceiling_area_m2)]

    is_floor = np.zeros(ijk.shape[0], bool)
    for lv in storey_levels:
        is_floor[judge.floor_leaves(lv, judge.clearance_rows)] = True
    for lv in landing_levels:
        # a landing shares its height with whatever else stands there (shelves, sills): headroom needed
        is_floor[judge.floor_leaves(lv, judge.headroom_rows)] = True
    is_ceiling = np.zeros(ijk.shape[0], bool)
    for lv in ceilings:
        is_ceiling[judge.ceiling_leaves(lv)] = True
    is_ceiling &= ~is_floor
    return StoreyResult(
        storeys=_storey_records(storey_levels, landing_levels, ceilings, judge.top_z, cfg),
        leaf_storey=_leaf_storey(judge.fine.kb, is_ceiling, storey_levels, ceilings, cfg),
        is_floor=is_floor,
        is_ceiling=is_ceiling,
        histogram=ZHistogram(judge.bin_z, judge.counts, np.array([lv.peak for lv in levels], np.int64),
                             threshold),
    )


def _peaks(counts: np.ndarray, height: float, prominence: float | None = None) -> np.ndarray:
    """Peak bins at or above ``height`` (and ``prominence``, when given); zero bins padded at both ends so
    edge maxima count (thesis 4.3.1)."""
    padded = np.concatenate([[0], counts, [0]])
    peaks, _ = find_peaks(padded, height=max(height, 1e-9), prominence=prominence)
    return peaks - 1


def _storey_levels(floors: list[_Level], judge: _LevelJudge, use_votes: bool, cfg: StoreyConfig) -> list[_Level]:
    """Floors that start a storey, bottom-up: large enough, and not over (or under) the footprint of a
    better floor less than ``min_storey_height_m`` away.

    A table top, a counter or a slab underside lies over another floor's footprint within a storey height;
    a dais, a mezzanine or the other half of a split level lies beside it. Floors are taken best first: most
    trajectory votes (what the scanner walked on), else most walkable area.
    """
    if not floors:
        return []
    largest = max(lv.walkable_m2 for lv in floors)
    order = sorted(floors, key=lambda lv: (lv.votes if use_votes else 0, lv.walkable_m2), reverse=True)
    chosen: list[_Level] = []
    for lv in order:
        near = [other for other in chosen if abs(lv.z_m - other.z_m) < cfg.min_storey_height_m]
        area_m2 = judge.free_area_m2(lv, near)
        if area_m2 < max(cfg.min_floor_area_m2, cfg.min_storey_area_fraction * largest):
            continue
        if near:  # a partial storey: a room of its own, walked like the floor beside it
            if area_m2 < cfg.min_partial_storey_area_m2:
                continue
            walk_density = min(other.votes / max(other.walkable_m2, 1e-9) for other in near)
            if use_votes and lv.votes < cfg.min_partial_walk_share * walk_density * area_m2:
                continue
        chosen.append(lv)
    return sorted(chosen, key=lambda lv: lv.z_m)


def _between_storeys(z_m: float, storey_z: list[float], cfg: StoreyConfig) -> bool:
    """Whether ``z_m`` lies between two consecutive storey floors, ``min_landing_height_m`` clear of both."""
    return any(below + cfg.min_landing_height_m <= z_m <= above - cfg.min_landing_height_m
               for below, above in zip(storey_z, storey_z[1:], strict=False))


def _storey_records(
    storeys: list[_Level], landings: list[_Level], ceilings: list[_Level], top_z: float, cfg: StoreyConfig
) -> tuple[Storey, ...]:
    ceiling_z = sorted(lv.z_m for lv in ceilings)
    storey_z = [lv.z_m for lv in storeys]
    records = []
    for lv, landing in sorted([(lv, False) for lv in storeys] + [(lv, True) for lv in landings],
                              key=lambda pair: pair[0].z_m):
        above = [z for z in ceiling_z if z >= lv.z_m + cfg.min_headroom_m]
        number = int(np.searchsorted(storey_z, lv.z_m + 1e-9)) - 1
        records.append(Storey(number, lv.z_m, above[0] if above else top_z, landing, lv.walkable_m2))
    return tuple(records)


def _leaf_storey(
    kb: np.ndarray, is_ceiling: np.ndarray, storeys: list[_Level], ceilings: list[_Level], cfg: StoreyConfig
) -> np.ndarray:
    """Storey of each leaf: from the storey's slab bottom (ceiling just below its floor) to the next one's.

    Ceiling leaves belong to the storey whose ceiling they are (the one below the slab), as a reader of a
    plan expects; every other leaf of a slab belongs to the storey it is the floor of.
    """
    leaf_storey = np.full(kb.shape[0], -1, np.int16)
    if not storeys:
        return leaf_storey
    starts = []
    for lv in storeys:
        slab = [c.lo for c in ceilings if c.hi < lv.lo and lv.z_m - c.z_m <= cfg.max_slab_thickness_m]
        starts.append(min(slab, default=lv.lo))
    leaf_storey[:] = np.searchsorted(np.array(starts), kb, side="right") - 1
    floor_rows = np.array([lv.lo for lv in storeys])
    leaf_storey[is_ceiling] = np.searchsorted(floor_rows, kb[is_ceiling], side="right") - 1
    return leaf_storey


def _trajectory_votes(
    index: VerticalIndex, trajectory: np.ndarray, frame: OctreeFrame, bin_z: np.ndarray, cfg: StoreyConfig
) -> np.ndarray:
    """(nk,) int64: trajectory samples whose next surface below lies at scanner height below them."""
    cells = np.floor((trajectory - frame.origin) / frame.leaf_size_m).astype(np.int64)
    surface = index.surface_below(cells)
    found = surface >= 0
    height_m = trajectory[found, 2] - bin_z[surface[found]]
    ok = (height_m >= cfg.trajectory_height_min_m) & (height_m <= cfg.trajectory_height_max_m)
    return np.bincount(surface[found][ok], minlength=index.nk)


def slab_leaves(ijk: np.ndarray, storeys: tuple[Storey, ...], *, frame: OctreeFrame,
                max_slab_thickness_m: float) -> np.ndarray:
    """Leaves inside the slab under an upper storey's floor (stairwell edges, slab faces): structure.

    Parameters
    ----------
    ijk : (n, 3) int
        Deepest-level cells of the full leaves.
    storeys : tuple of Storey
        As detected; landings and the lowest storey have no slab below them in a scan.

    Returns
    -------
    (n,) bool
        True for leaves whose centre lies between ``max_slab_thickness_m`` and one leaf below the floor of a
        real storey above the lowest one.

    Examples
    --------
    >>> frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=0.1, depth=6)
    >>> cells = np.array([[0, 0, 5], [0, 0, 28], [0, 0, 26], [0, 0, 30]])
    >>> s = (Storey(0, 0.5, 2.6, False, 50.0), Storey(1, 3.05, 5.6, False, 50.0))
    >>> slab_leaves(cells, s, frame=frame, max_slab_thickness_m=0.5).tolist()
    [False, True, True, False]
    """
    z_m = frame.origin[2] + (ijk[:, 2] + 0.5) * frame.leaf_size_m
    inside = np.zeros(ijk.shape[0], bool)
    for storey in storeys[1:]:
        if not storey.landing:
            inside |= (z_m >= storey.floor_z_m - max_slab_thickness_m) & (
                z_m < storey.floor_z_m - frame.leaf_size_m)
    return inside

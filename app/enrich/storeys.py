"""Storeys, floors and ceilings from the z histogram of full leaves (thesis 3.2.1 and 4.3.1).

1. Histogram of full leaves per deepest-level z row (leaf-size bins), one empty bin padded at both ends so
   the lowest floor and the top ceiling count as peaks; ``scipy.signal.find_peaks`` above a percentile of
   the non-empty bins gives the horizontal levels of the building. A coarse leaf gives so few bins that the
   percentile may exceed the lowest floor, so peaks of the non-wall histogram that stand out by a landing's
   area (``min_landing_area_m2``) are levels too.
2. Each level is judged by its non-wall leaves (:class:`app.enrich.levels.LevelJudge`): *walkable* where no
   occupied leaf lies within ``min_headroom_m`` above it (and none in its 2 x 2-leaf column within a slab's
   thickness, so a slab underside seen through a hole in the floor above is not walkable) but something
   lies above at all; *ceiling-like* where the mirror image holds below it. Trajectory votes (samples at
   scanner height above the level) go to the nearest level, so a slab's top and underside do not share them.
3. Floors: levels seen from above (more walkable area than area free below only); with a trajectory,
   levels the scanner was carried ``trajectory_height_min_m .. trajectory_height_max_m`` above, without one,
   levels with ``min_floor_area_m2`` of walkable area. Best walked (or largest) first, a floor is a storey
   with the walkable area of its connected regions that do not lie over a better floor less than
   ``min_storey_height_m`` away (``max_storey_overlap``): table tops, counters and slab undersides lie over
   their floor, a dais, a mezzanine or the other half of a split level beside it. Such a partial storey needs
   ``min_partial_storey_area_m2`` and, with a trajectory, ``min_partial_walk_share`` of the walk density of
   the floor beside it.
4. Landings: the other levels seen from above between storeys, ``min_landing_height_m`` clear of both, with
   ``min_landing_area_m2`` (and trajectory votes, if there is a trajectory); they keep the number of the
   storey below.
5. Ceilings: levels with ``min_ceiling_area_m2`` of ceiling-like area that are not floors. Levels of the
   non-wall histogram that stand out from their surroundings (peak prominence) by ``min_ceiling_area_m2`` are
   candidates too: in a building of many storeys the floors and slab undersides alone fill more than the top
   5 % of the bins, and the dropped ceilings of a few rooms stay under the all-leaf threshold. In a scan
   with no floor (a capture aimed at the ceiling) a surface with nothing under it counts as seen from below.
6. Labels: a leaf of a floor (ceiling) level is floor (ceiling) where its own column is free for
   ``surface_clearance_m`` above (below) it, which leaves out wall feet, furniture legs and the first riser.
   Orientation is not required there: on sparse, noisy scans a third of the floor leaves get tilted normals.
   Every leaf from a storey's slab underside up to the next storey's slab underside belongs to that storey.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from app.config import StoreyConfig
from app.enrich.levels import Level, LevelJudge
from app.errors import InvalidPointCloud
from app.frame import OctreeFrame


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
    judge = LevelJudge(ijk, orientation, frame, trajectory_local, cfg)
    use_votes = trajectory_local is not None
    threshold = float(np.percentile(judge.counts[judge.counts > 0], cfg.peak_percentile))
    levels = judge.levels(judge.counts, _peaks(judge.counts, threshold))
    voted = _voted_levels(judge, levels, frame=frame, cfg=cfg)
    # a level with more space free below (and not above) than free above is seen from below: a ceiling,
    # whatever the votes of stair treads next to it say (a platform open on both sides may be a floor)
    seen_from_above = [lv for lv in voted if 0 < lv.walkable_m2 >= lv.below_only_m2]
    floors = [lv for lv in seen_from_above if (
        lv.votes >= cfg.min_trajectory_points if use_votes else lv.walkable_m2 >= cfg.min_floor_area_m2)]
    storey_levels = _storey_levels(floors, judge, use_votes, cfg)
    landing_levels = _landing_levels(judge, voted, seen_from_above, storey_levels, use_votes, frame=frame,
                                     cfg=cfg)
    ceilings = _ceiling_levels(judge, levels, storey_levels, landing_levels, frame=frame, cfg=cfg)
    is_floor, is_ceiling = _surface_leaves(judge, ijk.shape[0], storey_levels, landing_levels, ceilings)
    return StoreyResult(
        storeys=_storey_records(storey_levels, landing_levels, ceilings, judge.top_z, cfg),
        leaf_storey=_leaf_storey(judge.fine.kb, is_ceiling, storey_levels, ceilings, cfg),
        is_floor=is_floor,
        is_ceiling=is_ceiling,
        histogram=ZHistogram(judge.bin_z, judge.counts, np.array([lv.peak for lv in levels], np.int64),
                             threshold),
    )


def _voted_levels(judge: LevelJudge, levels: list[Level], *, frame: OctreeFrame, cfg: StoreyConfig
                  ) -> list[Level]:
    """Step 1-2: ``levels`` (the peaks of all leaves above the percentile) and the peaks of the non-wall
    leaves that stand out by a landing's area, by height, with the trajectory votes shared out."""
    # a coarse leaf gives so few z bins that the percentile may exceed the lowest floor
    landing_leaves = frame.leaves_in_area(cfg.min_landing_area_m2)
    surface_peaks = _peaks(judge.surface_counts, 0.0, prominence=landing_leaves)
    extra = [lv for lv in judge.levels(judge.surface_counts, surface_peaks)
             if not any(o.lo <= lv.peak <= o.hi or lv.lo <= o.peak <= lv.hi for o in levels)]
    return judge.share_votes(sorted(levels + extra, key=lambda lv: lv.z_m))


def _landing_levels(judge: LevelJudge, voted: list[Level], seen_from_above: list[Level],
                    storey_levels: list[Level], use_votes: bool, *, frame: OctreeFrame, cfg: StoreyConfig
                    ) -> list[Level]:
    """Step 4: the landings, by height: levels seen from above that are no storey, and flat peaks in no
    band of ``voted``, between storeys with a landing's area (and votes, with a trajectory)."""
    storey_z = [lv.z_m for lv in storey_levels]
    taken = {row for lv in voted for row in range(lv.lo, lv.hi + 1)}
    flat_peaks = _peaks(judge.surface_counts, frame.leaves_in_area(cfg.min_landing_area_m2))
    flat_peaks = flat_peaks[[_between_storeys(judge.bin_z[p], storey_z, cfg) for p in flat_peaks.tolist()]]
    flat = judge.levels(judge.surface_counts, flat_peaks)
    candidates = [lv for lv in seen_from_above if lv not in storey_levels] + [
        lv for lv in flat if taken.isdisjoint(range(lv.lo, lv.hi + 1))]
    return sorted({lv for lv in candidates if _between_storeys(lv.z_m, storey_z, cfg)
                   and lv.walkable_m2 >= cfg.min_landing_area_m2
                   and (lv.votes >= cfg.min_trajectory_points or not use_votes)},
                  key=lambda lv: lv.z_m)


def _ceiling_levels(judge: LevelJudge, levels: list[Level], storey_levels: list[Level],
                    landing_levels: list[Level], *, frame: OctreeFrame, cfg: StoreyConfig) -> list[Level]:
    """Step 5: the ceilings among ``levels`` and the dropped ceilings, none of them a floor."""
    taken = {row for lv in levels for row in range(lv.lo, lv.hi + 1)}
    floor_set = set(storey_levels) | set(landing_levels)
    # The dropped ceilings of a few rooms can stay under the all-leaf threshold of a many-storey building
    # (its floors and slab undersides fill more than the top 5 % of the bins), so surface-leaf peaks that
    # stand out by ``min_ceiling_area_m2`` above their surroundings are candidates too. Prominence, not
    # height: clutter and stray points give every row of a furnished storey a surface background of a few m².
    min_prominence = frame.leaves_in_area(cfg.min_ceiling_area_m2)
    dropped_peaks = _peaks(judge.surface_counts, 0.0, prominence=min_prominence)
    dropped = [lv for lv in judge.levels(judge.surface_counts, dropped_peaks)
               if taken.isdisjoint(range(lv.lo, lv.hi + 1))]
    # with no floor in the scan (a capture aimed at the ceiling), a surface with nothing under it is seen
    # from below; in a scan with a floor, that is the floor itself or furniture on its holes
    return [lv for lv in levels + dropped if lv not in floor_set and (
        lv.ceiling_m2 + (0.0 if storey_levels else lv.nothing_below_m2) >= cfg.min_ceiling_area_m2)]


def _surface_leaves(judge: LevelJudge, n: int, storey_levels: list[Level], landing_levels: list[Level],
                    ceilings: list[Level]) -> tuple[np.ndarray, np.ndarray]:
    """Step 6: (n,) bool floor and ceiling leaves of the storeys, landings and ceilings."""
    is_floor = np.zeros(n, bool)
    for lv in storey_levels:
        is_floor[judge.floor_leaves(lv, judge.clearance_rows)] = True
    for lv in landing_levels:
        # a landing shares its height with whatever else stands there (shelves, sills): headroom needed
        is_floor[judge.floor_leaves(lv, judge.headroom_rows)] = True
    is_ceiling = np.zeros(n, bool)
    for lv in ceilings:
        is_ceiling[judge.ceiling_leaves(lv)] = True
    is_ceiling &= ~is_floor
    return is_floor, is_ceiling


def _peaks(counts: np.ndarray, height: float, prominence: float | None = None) -> np.ndarray:
    """Peak bins at or above ``height`` (and ``prominence``, when given); zero bins padded at both ends so
    edge maxima count (thesis 4.3.1)."""
    padded = np.concatenate([[0], counts, [0]])
    peaks, _ = find_peaks(padded, height=max(height, 1e-9), prominence=prominence)
    return peaks - 1


def _storey_levels(floors: list[Level], judge: LevelJudge, use_votes: bool, cfg: StoreyConfig) -> list[Level]:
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
    chosen: list[Level] = []
    for lv in order:
        near = [other for other in chosen if abs(lv.z_m - other.z_m) < cfg.min_storey_height_m]
        area_m2 = judge.free_area_m2(lv, near)
        if area_m2 < max(cfg.min_floor_area_m2, cfg.min_storey_area_fraction * largest):
            continue
        # the smaller of two levels less than a storey height apart is the partial one: a room of its own,
        # walked like the floor beside it
        if near and area_m2 < max(other.walkable_m2 for other in near):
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
    storeys: list[Level], landings: list[Level], ceilings: list[Level], top_z: float, cfg: StoreyConfig
) -> tuple[Storey, ...]:
    ceiling_z = sorted(lv.z_m for lv in ceilings)
    storey_z = [lv.z_m for lv in storeys]
    records = []
    for lv, landing in sorted([(lv, False) for lv in storeys] + [(lv, True) for lv in landings],
                              key=lambda pair: pair[0].z_m):
        above = [z for z in ceiling_z if z >= lv.z_m + cfg.min_headroom_m]
        number = int(np.searchsorted(storey_z, lv.z_m + 1e-9)) - 1
        records.append(Storey(number, lv.floor_z_m, above[0] if above else top_z, landing, lv.walkable_m2))
    return tuple(records)


def _leaf_storey(
    kb: np.ndarray, is_ceiling: np.ndarray, storeys: list[Level], ceilings: list[Level], cfg: StoreyConfig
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
    z_m = frame.centre_z(ijk[:, 2])
    inside = np.zeros(ijk.shape[0], bool)
    for storey in storeys[1:]:
        if not storey.landing:
            inside |= (z_m >= storey.floor_z_m - max_slab_thickness_m) & (
                z_m < storey.floor_z_m - frame.leaf_size_m)
    return inside

"""Candidate horizontal levels of a building and what its leaves say about each (used by
:mod:`app.enrich.storeys`): walkable and ceiling-like area, footprint, surface height, trajectory votes."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.arrays import unique_ints
from app.config import StoreyConfig
from app.enrich.columns import VerticalIndex, level_band
from app.enrich.normals import ORIENT_VERTICAL
from app.errors import InvalidTrajectory
from app.frame import OctreeFrame


@dataclass(frozen=True)
class Level:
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
    floor_z_m: float = float("nan")
    """Height of the band's surface one stands on [m]: :attr:`z_m` of its leaves with free space above
    them; the band's centroid ``z_m`` where none has."""


class LevelJudge:
    """Measures candidate levels of one building: areas on coarse columns, surface z, trajectory votes."""

    def __init__(self, ijk: np.ndarray, orientation: np.ndarray, frame: OctreeFrame,
                 trajectory_local: np.ndarray | None, cfg: StoreyConfig) -> None:
        self.fine = VerticalIndex(ijk)
        column_cells = frame.cells(cfg.column_size_m, minimum=2)
        self.coarse = VerticalIndex(ijk, column_cells)
        self.column_m2 = frame.length_m(column_cells) ** 2
        self.leaf_m2 = frame.leaf_area_m2
        self.surface = orientation != ORIENT_VERTICAL
        self.counts = np.bincount(self.fine.kb, minlength=self.fine.nk)
        self.surface_counts = np.bincount(self.fine.kb[self.surface], minlength=self.fine.nk)
        self.bin_z = frame.centre_z(self.fine.k0 + np.arange(self.fine.nk))
        self.top_z = float(self.bin_z[-1] + frame.length_m(0.5))
        self.skip_rows = frame.cells(cfg.floor_tolerance_m, minimum=1)
        self.headroom_rows = frame.cells_covering(cfg.min_headroom_m)
        self.slab_rows = frame.cells_covering(cfg.max_slab_thickness_m)
        self.clearance_rows = frame.cells_covering(cfg.surface_clearance_m)
        self.max_overlap = cfg.max_storey_overlap
        self.votes = np.zeros(self.fine.nk, np.int64)
        self.footprints: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        """Peak row -> sorted coarse column ids of the level's walkable area and of all its surface leaves."""
        self._measured: dict[tuple[int, int, int], tuple[Level, tuple[np.ndarray, np.ndarray]]] = {}
        """(peak, lo, hi) -> the level of that band and its footprints: the searches ask for the same band
        again (the peaks of the surface leaves, by height and by prominence)."""
        if trajectory_local is not None:
            self.votes = _trajectory_votes(self.coarse, np.asarray(trajectory_local, np.float64), frame,
                                           self.bin_z, cfg)
            if not self.votes.any():
                low, high = cfg.trajectory_height_min_m, cfg.trajectory_height_max_m
                raise InvalidTrajectory(
                    f"no trajectory sample lies {low}..{high} m above a scanned surface; check that the "
                    "trajectory is in the point cloud's coordinate system, or process without it")

    def levels(self, counts: np.ndarray, peaks: np.ndarray) -> list[Level]:
        """The levels of ``peaks`` in ``counts``; a lower peak inside a taller one's band is dropped."""
        bands: list[tuple[int, int, int]] = []
        for peak in sorted(peaks.tolist(), key=lambda p: -counts[p]):
            if not any(lo <= peak <= hi for _, lo, hi in bands):
                bands.append((peak, *level_band(counts, peak, self.skip_rows)))
        return [self._level(*band) for band in sorted(bands)]

    def _level(self, peak: int, lo: int, hi: int) -> Level:
        """The level of the band ``lo .. hi`` around ``peak``, measured once; its footprints become the
        peak's."""
        if (peak, lo, hi) not in self._measured:
            self._measured[peak, lo, hi] = self._measure(peak, lo, hi)
        level, self.footprints[peak] = self._measured[peak, lo, hi]
        return level

    def _measure(self, peak: int, lo: int, hi: int) -> tuple[Level, tuple[np.ndarray, np.ndarray]]:
        """The level of one band and its footprints (sorted coarse columns: walkable, all surface leaves)."""
        # free above on single-leaf columns (between furniture legs), and on 2 x 2-leaf columns for a slab's
        # thickness: a sparse scan leaves a fifth of the single leaves of a floor empty, and a slab underside
        # seen through such a hole would have free headroom above it
        leaves, up, down = self.fine.band_gaps(lo, hi, self.surface, self.skip_rows)
        _, coarse_up, _ = self.coarse.band_gaps(lo, hi, self.surface, self.skip_rows)
        walk = (up >= self.headroom_rows) & (coarse_up >= self.slab_rows)
        walkable_cols = unique_ints(self.coarse.col[leaves[walk]])
        seen_below = leaves[down >= self.headroom_rows]
        ceiling_m2 = unique_ints(self.fine.col[seen_below]).size * self.leaf_m2
        nothing_below_m2 = unique_ints(self.fine.col[leaves[down < 0]]).size * self.leaf_m2
        # a thin slab seen from both sides in one band is free above and below; only columns free below
        # and not above are seen from below alone
        below_only_m2 = np.setdiff1d(unique_ints(self.coarse.col[seen_below]), walkable_cols,
                                     assume_unique=True).size * self.column_m2
        # centroid of the band: under symmetric noise the surface itself, to a fraction of a leaf
        weights = self.surface_counts[lo : hi + 1]
        z_m = np.average(self.bin_z[lo : hi + 1], weights=weights) if weights.any() else self.bin_z[peak]
        votes = int(self.votes[max(lo - 1, 0) : hi + 2].sum())
        level = Level(peak, lo, hi, float(z_m), walkable_cols.size * self.column_m2, ceiling_m2,
                      below_only_m2, nothing_below_m2, votes, self._open_top_z(leaves, float(z_m)))
        return level, (walkable_cols, unique_ints(self.coarse.col[leaves]))

    def _open_top_z(self, surface: np.ndarray, centroid_m: float) -> float:
        """Centroid of a band's surface leaves (indices ``surface``) with a body's headroom free above them
        in their 2 x 2-leaf column, else ``centroid_m``.

        At a coarse leaf one band may hold both faces of a slab (0.2-0.35 m thick, two leaf rows of
        16 cm): its underside, seen from the storey below, would pull the floor a leaf or two below the top
        one stands on. The underside has the top's leaves straight above it in most 2 x 2 columns, even
        where a sparse scan left its own column without one.
        """
        gap = self.coarse.gap_above(self.coarse.col[surface], self.coarse.kb[surface])
        top = surface[gap >= self.headroom_rows]
        if top.size == 0:
            return centroid_m
        return float(np.mean(self.bin_z[self.fine.kb[top]]))

    def share_votes(self, levels: list[Level]) -> list[Level]:
        """``levels`` with each row's trajectory votes given to the nearest peak whose reach (band, one row
        below, two above: the surface noise a scanner sees first) holds the row, so the bands of a slab's
        top and underside, a leaf apart, do not both count the votes of the floor."""
        if not levels:
            return levels
        rows = np.arange(self.fine.nk)
        reach = [(rows >= lv.lo - 1) & (rows <= lv.hi + 2) for lv in levels]
        distance = np.stack(
            [np.where(r, np.abs(rows - lv.peak), np.inf) for r, lv in zip(reach, levels, strict=True)])
        owner = np.argmin(distance, axis=0)
        reached = np.isfinite(distance.min(axis=0))
        votes = np.bincount(owner[reached], weights=self.votes[reached], minlength=len(levels))
        return [dataclasses.replace(lv, votes=int(v)) for lv, v in zip(levels, votes, strict=True)]

    def free_area_m2(self, level: Level, others: list[Level]) -> float:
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

    def floor_leaves(self, lv: Level, clear_rows: int) -> np.ndarray:
        """Leaves of ``lv`` whose own column is free for ``clear_rows`` above the band (or empty above)."""
        leaves, up, _ = self.fine.band_gaps(lv.lo, lv.hi, np.ones_like(self.surface), self.skip_rows)
        return leaves[(up >= clear_rows) | (up < 0)]

    def ceiling_leaves(self, lv: Level) -> np.ndarray:
        """Leaves of ``lv`` whose own column is free for the surface clearance below the band."""
        leaves, _, down = self.fine.band_gaps(lv.lo, lv.hi, np.ones_like(self.surface), self.skip_rows)
        return leaves[(down >= self.clearance_rows) | (down < 0)]


def _trajectory_votes(
    index: VerticalIndex, trajectory: np.ndarray, frame: OctreeFrame, bin_z: np.ndarray, cfg: StoreyConfig
) -> np.ndarray:
    """(nk,) int64: trajectory samples whose next surface below lies at scanner height below them."""
    cells = frame.cells_of(trajectory)
    surface = index.surface_below(cells)
    found = surface >= 0
    height_m = trajectory[found, 2] - bin_z[surface[found]]
    ok = (height_m >= cfg.trajectory_height_min_m) & (height_m <= cfg.trajectory_height_max_m)
    return np.bincount(surface[found][ok], minlength=index.nk)

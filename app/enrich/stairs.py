"""Staircases from the sequence of their treads, at any heading and with any turn (thesis 3.2.3, extended).

1. Walking surfaces: leaves no earlier stage labelled wall with ``clear_above_m`` of empty cells
   straight above them (and, if their normal is vertical, no wall below them), at the mean height of their
   points (finer than the leaf; a sparse scan's tread of 0.25 x 0.9 m still holds a few such leaves at
   0.16 m).
2. :func:`app.enrich.stair_treads.find_staircases`: surfaces within two columns of each other and a riser
   in height are joined in 3D; sheets joined without a riser that are larger than a landing, or lie at a
   storey's floor, are levels; the rest falls into candidate staircases (treads and landings), accepted
   where they rise at least ``min_steps`` risers from a level they join, mostly in whole risers (not a
   slope). Straight flights at any angle, dog-leg, L, U and three-flight stairs with their landings,
   winders, spirals and open risers all are such sequences; ramps and sloped ceilings are not.
3. Leaves: in the columns of a staircase's surfaces everything from just above a surface down through its
   structure (risers, strings, soffit), whatever an earlier stage called it; in the ring of columns round it
   only leaves no stage claimed; never those at the height of the levels it joins (railings, higher up,
   stay obstacles).
4. Records: bounding box, bottom and top level and their storeys, the axis direction of steepest ascent,
   riser (the count that puts the tread heights on a regular grid), going, width, and the measured walking
   surface per cell, which the navigation graph follows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from app.config import StairConfig, check_stair_config
from app.constants import NO_STOREY
from app.enrich.normals import ORIENT_VERTICAL
from app.enrich.stair_treads import Staircase, StaircaseRules, filled_below, find_staircases, open_above
from app.enrich.storeys import Storey
from app.frame import OctreeFrame, cell_corners

#: share of the height variance of a staircase one plane explains when it is a straight flight
STRAIGHT_FIT = 0.9
#: a leaf with a vertical normal is no walking surface where at least this share of the column from
#: ``clear_above_m`` to twice that below it is occupied (a wall below a gap in a sparse scan)
WALL_BELOW = 0.5
#: share of a tread's leaves that hold a surface in the sparsest scan (about one cell in two)
FILL = 0.5


@dataclass(frozen=True)
class StairFlight:
    """One staircase (a straight flight or flights with their landings, winders, a spiral); lengths in
    metres in the local frame."""

    footprint_m: tuple[float, float, float, float]
    """(x0, y0, x1, y1) bounding box of its treads and landings."""
    bottom_z_m: float
    top_z_m: float
    bottom_storey: int
    """Storey whose floor the flight starts on (the storey it rises within if it starts on a landing)."""
    top_storey: int
    direction: str
    """Direction of ascent: '+x', '-x', '+y' or '-y'."""
    riser_m: float
    tread_m: float
    width_m: float
    pitch_deg: float
    n_leaves: int
    n_risers: int
    surface_z_m: np.ndarray | None = field(default=None, compare=False, repr=False)
    """(i1 - i0, j1 - j0) float32 over the footprint's cells: height of its walking surface (treads and
    landings; the highest where it passes over itself), NaN where none was seen; the graph follows it."""


@dataclass(frozen=True)
class StairLanding:
    """A flat platform joining flights (e.g. the turn of a U-turn stair); part of the staircase."""

    footprint_m: tuple[float, float, float, float]
    z_m: float
    storey: int
    """Storey whose band the landing lies in."""
    flights: tuple[int, ...]
    """Indices into ``StairResult.flights`` of the flights that start or end on it."""
    n_leaves: int


@dataclass(frozen=True)
class StairResult:
    """Stair leaves, flights, landings and the 2D evidence behind them."""

    is_stair: np.ndarray
    """(n,) bool."""
    flights: tuple[StairFlight, ...]
    landings: tuple[StairLanding, ...]
    responses: dict[int, dict[str, np.ndarray]]
    """Evidence under key 0 (empty when no leaf is available): (nx, ny) grids indexed [i, j], ``height``
    (highest walking surface per column that is no level, NaN without) and ``regions`` (int32: 1 + the
    index of the staircase whose surface a column holds, 0 none)."""
    grid_origin_m: tuple[float, float]
    """Local-frame (x, y) of the minimum corner of cell [0, 0] of every response grid."""


def no_staircases(n_leaves: int, frame: OctreeFrame) -> StairResult:
    """The result of a building without staircases (``n_leaves`` full leaves, none stair)."""
    origin = (float(frame.origin[0]), float(frame.origin[1]))
    return StairResult(np.zeros(n_leaves, dtype=bool), (), (), {}, origin)


def detect_stairs(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                  storeys: tuple[Storey, ...], available: np.ndarray, *, frame: OctreeFrame,
                  cfg: StairConfig, mean_z_m: np.ndarray | None = None,
                  floor: np.ndarray | None = None, ceiling: np.ndarray | None = None) -> StairResult:
    """Find the staircases (any heading and turn, with or without risers) and label their leaves.

    Landings between flights belong to their staircase (its leaves, its surface); ``StairResult.landings``
    stays empty.

    Parameters
    ----------
    ijk : (n, 3) int32
        Deepest-level cell coordinates of the full leaves (local frame, z up).
    orientation : (n,) int8
        ``ORIENT_*`` code of each leaf (:func:`app.enrich.normals.classify_orientation`): a leaf with a
        vertical normal is a walking surface only where no wall stands below it (a sparse scan gives many
        tread leaves no reliable normal, so the normal alone decides nothing).
    leaf_storey : (n,) int16
        Storey number of each leaf, ``NO_STOREY`` outside every storey. Not used to pick surfaces: a
        staircase in a storey the storey stage missed is found all the same.
    storeys : tuple of Storey
        Bottom-up; real storeys bound the bands, every storey gives flight ends a storey number.
    available : (n,) bool
        Leaves not yet labelled floor, ceiling or wall.
    frame : OctreeFrame
        Where cell (0, 0, 0) sits in the local frame and the leaf size.
    cfg : StairConfig
    mean_z_m : (n,) float, optional
        Mean point height of each leaf (local frame) [m], finer than the leaf; the leaf centre without.
    floor : (n,) bool, optional
        Leaves the storey stage labelled floor: walking surfaces too (the foot and head of a flight, a
        landing taken for a floor); without it only available leaves are.
    ceiling : (n,) bool, optional
        Leaves the storey stage labelled ceiling: candidate surfaces too, since the top treads of a flight lie
        at the height of the ceiling below the upper floor (a real ceiling has its slab straight above it,
        or, open above, forms a sheet larger than a landing: a level).

    Returns
    -------
    StairResult

    Raises
    ------
    ValueError
        If the array shapes disagree.
    InvalidConfig
        If ``cfg`` is outside its limits.
    """
    n = ijk.shape[0]
    if (ijk.shape != (n, 3) or orientation.shape != (n,) or leaf_storey.shape != (n,)
            or available.shape != (n,)):
        raise ValueError(f"detect_stairs needs ijk (n, 3) and (n,) orientation/leaf_storey/available; got "
                         f"{ijk.shape}, {orientation.shape}, {leaf_storey.shape}, {available.shape}")
    check_stair_config(cfg)  # stages may be called without a PipelineConfig around them
    free = np.asarray(available, dtype=bool)
    walkable = free | _flag(floor, n)
    if ceiling is not None:
        walkable = walkable | np.asarray(ceiling, dtype=bool)
    if not walkable.any():
        return no_staircases(n, frame)
    grid = _plan_grid(ijk, frame)
    centre_z = frame.centre_z(grid.k)
    z_m = centre_z if mean_z_m is None else np.where(np.isfinite(mean_z_m), mean_z_m, centre_z)
    surface = _walking_surfaces(ijk, orientation, walkable, frame, cfg)
    real_floors = np.array([st.floor_z_m for st in storeys if not st.landing], dtype=np.float64)
    found, level = find_staircases(ijk[surface], z_m[surface], real_floors, _rules(cfg, frame))
    labelled = _label_staircases(found, surface, z_m, free, grid, frame, storeys, cfg)
    height = np.full(grid.size, np.nan)
    top = surface[~level]
    np.fmax.at(height, grid.flat_idx[top], z_m[top])
    responses = {0: {"height": height.reshape(grid.shape), "regions": labelled.regions.reshape(grid.shape)}}
    return StairResult(labelled.is_stair, labelled.flights, (), responses,
                       (float(grid.origin_m[0]), float(grid.origin_m[1])))


def _flag(mask: np.ndarray | None, n: int) -> np.ndarray:
    """``mask`` as a bool array, all False when not given."""
    return np.asarray(mask, dtype=bool) if mask is not None else np.zeros(n, dtype=bool)


@dataclass(frozen=True)
class _PlanGrid:
    """The plan grid of the response rasters: the leaves' columns from the lowest (i, j) on."""

    i: np.ndarray
    """(n,) cell column i of each leaf."""
    j: np.ndarray
    """(n,) cell column j of each leaf."""
    k: np.ndarray
    """(n,) cell row of each leaf."""
    lo: np.ndarray
    """(2,) int64, the lowest (i, j): cell [0, 0] of the grid."""
    shape: tuple[int, int]
    origin_m: np.ndarray
    """(2,) local-frame (x, y) of the minimum corner of cell [0, 0] [m]."""
    flat_idx: np.ndarray
    """(n,) int64, index of each leaf's column in the flattened grid."""

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]


def _plan_grid(ijk: np.ndarray, frame: OctreeFrame) -> _PlanGrid:
    """The plan grid over the columns of ``ijk``."""
    i, j, k = (np.ascontiguousarray(ijk[:, a]) for a in range(3))
    lo = np.array([int(i.min()), int(j.min())], dtype=np.int64)
    shape = (int(i.max() - lo[0] + 1), int(j.max() - lo[1] + 1))
    flat_idx = (i - lo[0]).astype(np.int64) * shape[1] + (j - lo[1])
    return _PlanGrid(i=i, j=j, k=k, lo=lo, shape=shape,
                     origin_m=cell_corners(lo, frame.origin[:2], frame.leaf_size_m), flat_idx=flat_idx)


@dataclass(frozen=True)
class _Labelled:
    """The leaves, records and plan regions of the accepted staircases."""

    is_stair: np.ndarray
    """(n,) bool."""
    flights: tuple[StairFlight, ...]
    regions: np.ndarray
    """(grid size,) int32, 1 + the index of the staircase whose surface a column holds, 0 none."""


def _label_staircases(found: list[Staircase], surface: np.ndarray, z_m: np.ndarray, free: np.ndarray,
                      grid: _PlanGrid, frame: OctreeFrame, storeys: tuple[Storey, ...],
                      cfg: StairConfig) -> _Labelled:
    """Stair leaves, flight records and plan regions of the staircases ``found`` among the ``surface``
    leaves (indices into all leaves, whose heights are ``z_m``)."""
    is_stair = np.zeros(z_m.shape[0], dtype=bool)
    regions = np.zeros(grid.size, dtype=np.int32)
    flights: list[StairFlight] = []
    for index, stair in enumerate(found):
        nodes = surface[stair.nodes]
        regions[grid.flat_idx[nodes]] = index + 1
        leaves = _staircase_leaves(grid.flat_idx[nodes], z_m[nodes], grid.flat_idx, z_m, free,
                                   (stair.bottom_z_m, stair.top_z_m), grid.shape, cfg)
        is_stair[leaves] = True
        flights.append(_flight_record(stair, grid.i[nodes] - grid.lo[0], grid.j[nodes] - grid.lo[1],
                                      z_m[nodes], grid.origin_m, frame, storeys, int(leaves.size)))
    return _Labelled(is_stair=is_stair, flights=tuple(flights), regions=regions)


def _walking_surfaces(ijk: np.ndarray, orientation: np.ndarray, walkable: np.ndarray, frame: OctreeFrame,
                      cfg: StairConfig) -> np.ndarray:
    """Indices of the walkable leaves with ``clear_above_m`` open above them; a leaf with a vertical normal
    only where no wall stands below it (:data:`WALL_BELOW`)."""
    clear = max(1, frame.cells_covering(cfg.clear_above_m))
    vertical = walkable & (orientation == ORIENT_VERTICAL)
    below = filled_below(ijk, vertical, frame.cells_covering(cfg.clear_above_m),
                         frame.cells_covering(2 * cfg.clear_above_m))
    return np.flatnonzero(open_above(ijk, walkable & (~vertical | (below < WALL_BELOW)), clear))


def _rules(cfg: StairConfig, frame: OctreeFrame) -> StaircaseRules:
    """The staircase rules of ``cfg`` at the leaf size of ``frame``."""
    return StaircaseRules(
        leaf_size_m=frame.leaf_size_m, max_step_m=cfg.max_riser_m + cfg.dimension_tolerance_m,
        flat_tolerance_m=cfg.flat_tolerance_m, level_tolerance_m=cfg.level_tolerance_m,
        min_riser_m=cfg.min_riser_m, min_steps=cfg.min_steps,
        max_landing_cells=frame.leaves_in_area(cfg.max_landing_area_m2),
        min_riser_length_m=cfg.min_riser_length_m,
        riser_floor_m=cfg.min_riser_m - cfg.dimension_tolerance_m, min_riser_share=cfg.min_riser_share,
        min_partial_rise_m=cfg.min_partial_rise_m,
        min_surfaces=frame.leaves_in_area(FILL * (cfg.min_steps - 1) * cfg.min_tread_m * cfg.min_width_m),
    )


def _staircase_leaves(node_cell: np.ndarray, node_z: np.ndarray, flat_idx: np.ndarray, z_m: np.ndarray,
                      free: np.ndarray, ends_z: tuple[float, float],
                      shape: tuple[int, int], cfg: StairConfig) -> np.ndarray:
    """Leaves of a staircase: from its walking surfaces down through its structure, not the levels it joins.

    In the columns of its surfaces every leaf from ``surface_margin_m`` above a surface down to
    ``depth_below_nosing_m`` below it is stair (risers, strings, soffit; also what an earlier stage took for
    wall, floor or ceiling); in the ring of columns round them (end risers, side faces) only leaves no stage
    claimed. Leaves at the height of the two levels it joins are not stair. Where a staircase passes over
    itself (a spiral's last turn), the lowest and highest surface of a column both count.
    """
    ii, jj = np.divmod(node_cell, shape[1])
    i0, j0 = int(ii.min()) - 1, int(jj.min()) - 1
    box = (int(ii.max()) - i0 + 2, int(jj.max()) - j0 + 2)
    local = (ii - i0) * box[1] + (jj - j0)
    low = np.full(box[0] * box[1], np.inf)
    high = np.full(box[0] * box[1], -np.inf)
    np.minimum.at(low, local, node_z)
    np.maximum.at(high, local, node_z)
    own = np.isfinite(low).reshape(box)
    low, high = low.reshape(box), high.reshape(box)
    ring_low = -ndimage.grey_dilation(np.where(own, -low, -np.inf), size=(3, 3), mode="constant",
                                      cval=-np.inf)
    ring_high = ndimage.grey_dilation(np.where(own, high, -np.inf), size=(3, 3), mode="constant",
                                      cval=-np.inf)
    ring = ~own & np.isfinite(ring_low)
    low, high = np.where(own, low, ring_low).ravel(), np.where(own, high, ring_high).ravel()
    li, lj = np.divmod(flat_idx, shape[1])
    li, lj = li - i0, lj - j0
    inside = (li >= 0) & (li < box[0]) & (lj >= 0) & (lj < box[1])
    cand = np.flatnonzero(inside)
    cell = li[cand] * box[1] + lj[cand]
    z = z_m[cand]
    up, down = cfg.surface_margin_m, cfg.depth_below_nosing_m
    near = (((z <= low[cell] + up) & (z >= low[cell] - down))
            | ((z <= high[cell] + up) & (z >= high[cell] - down)))
    tol = cfg.level_tolerance_m
    ok = (near & (np.abs(z - ends_z[0]) > tol) & (np.abs(z - ends_z[1]) > tol)
          & (own.ravel()[cell] | (ring.ravel()[cell] & free[cand])))
    return cand[ok]


def _flight_record(stair: Staircase, ci: np.ndarray, cj: np.ndarray, z: np.ndarray, grid_origin_m: np.ndarray,
                   frame: OctreeFrame, storeys: tuple[Storey, ...], n_leaves: int) -> StairFlight:
    """The record of a staircase: bounding box, end heights and storeys, main ascent direction, steps.

    The direction is that of the steepest axis of the least-squares plane through its surfaces; the width
    that of its plan (holes closed); the going follows from the plane's pitch where one plane fits (a
    straight flight at any heading), else from the plan area over the width and the treads.
    """
    design = np.column_stack([np.ones_like(z), ci, cj]).astype(np.float64)
    coef = np.linalg.lstsq(design, z, rcond=None)[0]
    axis = 0 if abs(coef[1]) >= abs(coef[2]) else 1
    direction = ("+" if coef[1 + axis] >= 0 else "-") + ("x" if axis == 0 else "y")
    box = (int(ci.min()), int(ci.max()) + 1, int(cj.min()), int(cj.max()) + 1)
    grid = np.full((box[1] - box[0], box[3] - box[2]), -np.inf, dtype=np.float32)
    np.maximum.at(grid, (ci - box[0], cj - box[2]), z.astype(np.float32))
    grid[~np.isfinite(grid)] = np.nan
    # the plan with a sparse scan's holes closed; its width is twice the largest distance to its edge
    plan = ndimage.binary_closing(np.pad(np.isfinite(grid), 2), iterations=2)
    width = frame.length_m(max(2.0 * float(ndimage.distance_transform_edt(plan).max()) - 1.0, 1.0))
    residual = z - design @ coef
    explained = 1.0 - float(residual.var()) / max(float(z.var()), 1e-12)
    slope = math.hypot(coef[1], coef[2]) / frame.length_m(1)  # rise per cell over a cell's length
    if explained >= STRAIGHT_FIT and slope > 0:  # one plane: a straight flight, whose pitch gives the going
        tread = stair.riser_m / slope
    else:  # turning: the walking length (plan area over width) over the treads
        tread = frame.area_m2(float(plan.sum())) / width / max(stair.n_risers - 1, 1)
    fallback = _snap(stair.bottom_z_m, stair.riser_m, storeys, NO_STOREY)
    return StairFlight(footprint_m=_box_m(box, grid_origin_m, frame.leaf_size_m), bottom_z_m=stair.bottom_z_m,
                       top_z_m=stair.top_z_m, bottom_storey=fallback,
                       top_storey=_snap(stair.top_z_m, stair.riser_m, storeys, fallback), direction=direction,
                       riser_m=stair.riser_m, tread_m=tread, width_m=width,
                       pitch_deg=math.degrees(math.atan2(stair.riser_m, tread)), n_leaves=int(n_leaves),
                       n_risers=stair.n_risers, surface_z_m=grid)


def _snap(z: float, riser_m: float, storeys: tuple[Storey, ...], band_storey: int) -> int:
    """Number of the storey whose floor lies within a riser of ``z``, else the band's storey."""
    if storeys:
        nearest = min(storeys, key=lambda s: abs(s.floor_z_m - z))
        if abs(nearest.floor_z_m - z) <= riser_m:
            return int(nearest.number)
        below = [s for s in storeys if s.floor_z_m <= z]
        if below:
            return int(max(below, key=lambda s: s.floor_z_m).number)
    return band_storey


def _box_m(cells: tuple[int, int, int, int], grid_origin_m: np.ndarray,
           leaf_size_m: float) -> tuple[float, float, float, float]:
    i0, i1, j0, j1 = cells
    x0, y0 = cell_corners(np.array([i0, j0]), grid_origin_m, leaf_size_m).tolist()
    x1, y1 = cell_corners(np.array([i1, j1]), grid_origin_m, leaf_size_m).tolist()
    return (x0, y0, x1, y1)

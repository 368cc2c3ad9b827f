"""Stair flights and their landings among the not yet labelled leaves (thesis 3.2.3 and 4.3.3, extended).

Per storey band (from one real floor to the next, so a flight is never cut where ``leaf_storey`` changes):

1. 2D histograms (leaf resolution) of upward-facing leaves (horizontal ones and column tops) and of vertical
   ones, and the height of the lowest upward surface per column.
2. Matched filters: box-car on the horizontal histogram, alternating rows at tread spacing on the vertical
   one (``scipy.ndimage.correlate1d``, both axes), and per ascent direction the local slope of the height map
   (a Gaussian-weighted plane). Open treads have no risers, so the vertical response can raise the combined
   score but never veto it.
3. Geometric mean, Gaussian smoothing, ``scipy.ndimage.label`` per direction (a U-turn's two runs ascend in
   opposite directions and so never merge).
4. Per region: sparse bounding-box rows and columns pruned, a robust plane; the height profile along the run
   gives the tread (periodogram) and riser, phase and the extent of the flight (step-function fit), and
   whether it ends on a floor or on a flat landing; the width is refined across the run; on the footprint,
   scaled-MAD outliers out, least-squares plane: pitch, cross tilt and Pearson |r|; riser, tread, width and
   step-count limits.
5. Landings: flat platforms at flight ends that are not storey floors (or storeys flagged as landings).

Leaves labelled stair are available leaves of a flight or landing footprint near the stair surface (treads,
risers, nosings, strings) and not those far above it (railings are obstacles); treads and landing surfaces
an earlier stage took for floor or ceiling are claimed back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.config import StairConfig, check_stair_config
from app.constants import NO_STOREY
from app.enrich.normals import ORIENT_HORIZONTAL
from app.enrich.stair_filters import (
    DIRECTIONS,
    column_tops,
)
from app.enrich.stair_flight import FlightFit, accept_region
from app.enrich.stair_landings import LandingFit, find_landings
from app.enrich.stair_regions import band_grids
from app.enrich.storeys import Storey


@dataclass(frozen=True)
class StairFlight:
    """One straight flight; lengths in metres in the local frame."""

    footprint_m: tuple[float, float, float, float]
    """(x0, y0, x1, y1) from the first to the last riser and across the run."""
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
    """Per band (keyed by the storey number of its floor) (nx, ny) grids indexed [i, j]: ``vertical``,
    ``horizontal``, ``slope`` and ``combined`` responses in [0, 1] and ``regions`` (int32 labels)."""
    grid_origin_m: tuple[float, float]
    """Local-frame (x, y) of the minimum corner of cell [0, 0] of every response grid."""


def detect_stairs(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                  storeys: tuple[Storey, ...], available: np.ndarray, *, leaf_size_m: float,
                  origin_m: np.ndarray, cfg: StairConfig) -> StairResult:
    """Find the stair flights (any of the four ascent directions, with or without risers) and landings.

    Parameters
    ----------
    ijk : (n, 3) int32
        Deepest-level cell coordinates of the full leaves (Manhattan-aligned local frame, z up).
    orientation : (n,) int8
        ``ORIENT_*`` code of each leaf (:func:`app.enrich.normals.classify_orientation`).
    leaf_storey : (n,) int16
        Storey number of each leaf, ``NO_STOREY`` outside every storey (those leaves are ignored).
    storeys : tuple of Storey
        Bottom-up; real storeys bound the bands, landings only give flight ends a storey number.
    available : (n,) bool
        Leaves not yet labelled floor, ceiling or wall.
    leaf_size_m : float
        Edge of a leaf [m].
    origin_m : (3,) float
        Local-frame coordinates of the minimum corner of cell (0, 0, 0) [m].
    cfg : StairConfig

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
    origin = np.asarray(origin_m, dtype=np.float64).reshape(3)
    is_stair = np.zeros(n, dtype=bool)
    in_storey = leaf_storey != NO_STOREY
    pick = np.asarray(available, dtype=bool) & in_storey
    if not pick.any():
        return StairResult(is_stair, (), (), {}, (float(origin[0]), float(origin[1])))
    # contiguous columns: reductions and gathers along axis 0 of an (n, 3) int32 array are much slower
    cols = [np.ascontiguousarray(ijk[:, a]) for a in range(3)]
    lo = np.array([int(c[in_storey].min()) for c in cols[:2]], dtype=np.int64)
    shape = (int(cols[0][in_storey].max() - lo[0] + 1), int(cols[1][in_storey].max() - lo[1] + 1))
    grid_origin = origin[:2] + lo * leaf_size_m
    z_m = origin[2] + (cols[2] + 0.5) * leaf_size_m
    flights: list[StairFlight] = []
    landings: list[StairLanding] = []
    responses: dict[int, dict[str, np.ndarray]] = {}
    for number, z_lo, z_hi in _bands(storeys, float(z_m[pick].min()), float(z_m[pick].max())):
        # every leaf of the band: occupancy decides column tops, and a landing the storey stage took for a
        # floor is claimed back; flights are looked for among the available leaves only
        band = np.flatnonzero(in_storey & (z_m >= z_lo - leaf_size_m) & (z_m < z_hi + leaf_size_m))
        band_ij = np.column_stack([cols[0][band] - lo[0], cols[1][band] - lo[1]]).astype(np.int64)
        top = column_tops(band_ij, z_m[band], shape)
        upward = (orientation[band] == ORIENT_HORIZONTAL) | top
        free = np.asarray(available, dtype=bool)[band]
        if not free.any():
            continue
        z_band = z_m[band]
        grids = band_grids(band_ij, z_band, orientation[band], free, top, z_lo, shape, leaf_size_m, cfg)
        band_flights: list[FlightFit] = []
        for direction, window, region in grids.pop("candidates"):
            found = accept_region(region, window, grids["height"], direction, band_ij, z_band, upward, free,
                                  storeys, number, leaf_size_m=leaf_size_m, cfg=cfg)
            if found is not None and not _overlaps(found.cells, [f.cells for f in band_flights]):
                band_flights.append(found)
        band_landings = find_landings(band_flights, shape, band_ij, z_band, upward, free,
                                      leaf_size_m=leaf_size_m, cfg=cfg)
        first = len(flights)
        for f in band_flights:
            is_stair[band[f.leaves]] = True
            flights.append(_flight_record(f, grid_origin, leaf_size_m))
        for land in band_landings:
            is_stair[band[land.leaves]] = True
            landings.append(_landing_record(land, grid_origin, leaf_size_m, number, first))
        responses[number] = {k: v for k, v in grids.items() if k != "height"}
    return StairResult(is_stair, tuple(flights), tuple(landings), responses,
                       (float(grid_origin[0]), float(grid_origin[1])))


def _bands(storeys: tuple[Storey, ...], z_min: float, z_max: float) -> list[tuple[int, float, float]]:
    """(storey number, z from, z to) from each real floor to the next (the last to the top of the data)."""
    real = sorted((s for s in storeys if not s.landing), key=lambda s: s.floor_z_m)
    if not real:
        return [(NO_STOREY, z_min, z_max)]
    tops = [s.floor_z_m for s in real[1:]] + [max(z_max, real[-1].floor_z_m)]
    return [(int(s.number), float(s.floor_z_m), float(top)) for s, top in zip(real, tops, strict=True)]


def _overlaps(cells: tuple[int, int, int, int], others: list[tuple[int, int, int, int]]) -> bool:
    """Whether a cell box (i0, i1, j0, j1) covers more than half of a smaller already accepted one."""
    for o in others:
        inter = (max(0, min(cells[1], o[1]) - max(cells[0], o[0]))
                 * max(0, min(cells[3], o[3]) - max(cells[2], o[2])))
        smaller = min((cells[1] - cells[0]) * (cells[3] - cells[2]), (o[1] - o[0]) * (o[3] - o[2]))
        if inter > 0.5 * smaller:
            return True
    return False


def _flight_record(f: FlightFit, grid_origin_m: np.ndarray, leaf_size_m: float) -> StairFlight:
    axis, _ = DIRECTIONS[f.direction]
    i0, i1, j0, j1 = f.cells
    return StairFlight(footprint_m=_box_m(f.cells, grid_origin_m, leaf_size_m), bottom_z_m=f.bottom[0],
                       top_z_m=f.top[0], bottom_storey=f.bottom[1], top_storey=f.top[1],
                       direction=f.direction,
                       riser_m=f.riser_m, tread_m=f.tread_m,
                       width_m=(j1 - j0 if axis == 0 else i1 - i0) * leaf_size_m,
                       pitch_deg=math.degrees(math.atan2(f.riser_m, f.tread_m)), n_leaves=int(f.leaves.size),
                       n_risers=f.n_risers)


def _landing_record(land: LandingFit, grid_origin_m: np.ndarray, leaf_size_m: float, storey: int,
                    first_flight: int) -> StairLanding:
    return StairLanding(footprint_m=_box_m(land.cells, grid_origin_m, leaf_size_m), z_m=land.z_m,
                        storey=storey, flights=tuple(first_flight + f for f in land.flights),
                        n_leaves=int(land.leaves.size))


def _box_m(cells: tuple[int, int, int, int], grid_origin_m: np.ndarray,
           leaf_size_m: float) -> tuple[float, float, float, float]:
    i0, i1, j0, j1 = cells
    gx, gy = float(grid_origin_m[0]), float(grid_origin_m[1])
    return (gx + i0 * leaf_size_m, gy + j0 * leaf_size_m, gx + i1 * leaf_size_m, gy + j1 * leaf_size_m)

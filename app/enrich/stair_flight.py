"""From one candidate region to an accepted stair flight, and from flight ends to landings.

Grids are those of one storey band (axis 0 = x, axis 1 = y); ``ij`` and ``z_m`` are the band's leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.config import StairConfig
from app.enrich.stair_filters import DIRECTIONS
from app.enrich.stair_fit import (
    LEVEL_TOLERANCE_RISERS,
    OUTLIER_SIGMAS,
    check_flight_limits,
    fit_steps,
    flight_extent,
    prune_lines,
    refine_across,
    robust_plane,
    tread_period,
)
from app.enrich.storeys import Storey

MIN_REGION_CELLS = 20
REFITS = 2
ACROSS_GROWTH_M = 0.5  # how far the width refinement may reach beyond the smoothed region, each side


@dataclass(frozen=True)
class FlightFit:
    """An accepted flight in band-grid terms."""

    cells: tuple[int, int, int, int]
    """(i0, i1, j0, j1) cell box, stops exclusive."""
    leaves: np.ndarray
    """Indices into the band's leaves labelled stair."""
    direction: str
    bottom: tuple[float, int, bool]
    """(z [m], storey number, on a platform: flat in the data or a storey flagged as landing)."""
    top: tuple[float, int, bool]
    riser_m: float
    tread_m: float
    n_risers: int
    end_strips: tuple[tuple[int, int, int, int], tuple[int, int, int, int]]
    """Cell boxes one tread beyond the bottom and the top riser, where a landing would be."""


@dataclass(frozen=True)
class LandingFit:
    """A landing in band-grid terms."""

    cells: tuple[int, int, int, int]
    z_m: float
    flights: tuple[int, ...]
    """Indices into the band's accepted flights."""
    leaves: np.ndarray


def accept_region(region: np.ndarray, window: tuple[slice, slice], height_m: np.ndarray, direction: str,
                  ij: np.ndarray, z_m: np.ndarray, upward: np.ndarray, available: np.ndarray,
                  storeys: tuple[Storey, ...], band_storey: int, *, leaf_size_m: float,
                  cfg: StairConfig) -> FlightFit | None:
    """Fit and check one candidate region; the flight or None if it is not a stair flight.

    Parameters
    ----------
    region : (wx, wy) bool array
        The candidate region inside ``window``.
    window : (slice, slice)
        Where ``region`` lies in the band grid.
    height_m : (nx, ny) float array
        Mean height of the horizontal leaves per cell, NaN without.
    direction : str
        Ascent direction the region was found for.
    ij : (n, 2) int array, z_m : (n,) float array
        Cells and heights of all leaves of the band.
    upward, available : (n,) bool arrays
        Horizontal leaves and column tops; leaves no earlier stage claimed.
    storeys : tuple of Storey
        All storeys (landings included) to snap flight ends to.
    band_storey : int
        Storey number of the band, for flight ends on no storey floor.
    leaf_size_m : float
    cfg : StairConfig
    """
    axis, sign = DIRECTIONS[direction]
    cells = prune_lines(region, min_line_fill=cfg.min_line_fill) & np.isfinite(height_m[window])
    if cells.sum() < MIN_REGION_CELLS:
        return None
    ci, cj = np.nonzero(cells)
    ci, cj = ci + window[0].start, cj + window[1].start
    z = height_m[ci, cj]
    # the region's own plane only steers the profile; the stair limits are checked on the final footprint,
    # whose width the region (narrowed by smoothing and noise) may lack
    plane, _ = robust_plane(ci, cj, z, min_sigma_m=leaf_size_m / 2)
    if sign * plane.coef[1 + axis] <= 0:
        return None
    u, a = (ci, cj) if axis == 0 else (cj, ci)
    run = (int(u.min()), int(u.max()) + 1)
    region_across = (int(a.min()), int(a.max()) + 1)
    # height profile along the ascent over the whole band: the flight may reach beyond its region, and
    # what lies beyond its ends tells whether it ends on a platform
    rows = np.arange(height_m.shape[axis])
    a0, a1 = region_across
    strip = height_m[rows, a0:a1] if axis == 0 else height_m[a0:a1, rows].T
    profile, support = _row_median(strip)
    centre = (a0 + a1 - 1) / 2
    on_plane = plane.at(rows, centre) if axis == 0 else plane.at(centre, rows)
    s_rows = sign * (rows + 0.5) * leaf_size_m
    order = np.argsort(s_rows)
    s_rows, profile, support, on_plane = s_rows[order], profile[order], support[order], on_plane[order]
    core_s = np.sort(sign * (np.array(run) + np.array([0.5, -0.5])) * leaf_size_m)
    with np.errstate(invalid="ignore"):  # rows far off the region's plane (a slab edge, clutter) do not fit
        fits = np.abs(profile - on_plane) <= OUTLIER_SIGMAS * plane.sigma_m
    core = (s_rows >= core_s[0]) & (s_rows <= core_s[1]) & (support > 0) & fits
    weight = support[core].astype(np.float64)
    period = tread_period(s_rows[core], profile[core], weight, min_tread_m=cfg.min_tread_m / 2,
                          max_tread_m=cfg.max_tread_m + cfg.dimension_tolerance_m)
    if period is None:
        return None
    step_m = min(0.005, leaf_size_m / 10)
    steps = fit_steps(s_rows[core], profile[core], weight, min_tread_m=period - leaf_size_m,
                      max_tread_m=period + leaf_size_m, step_m=step_m)
    extent = None
    # A small region gives a rough model; refit on the rows of the extent it reaches and look again, so the
    # tread length no longer drifts over a long flight.
    for _ in range(REFITS):
        if steps is None or steps.riser_m <= 0:
            return None
        extent = flight_extent(s_rows, profile, steps, (float(core_s[0]), float(core_s[1])))
        if extent is None:
            return None
        span = steps.phase_m + np.array([extent[0], extent[1] + 1]) * steps.tread_m
        rows_in = np.flatnonzero((s_rows >= span[0]) & (s_rows < span[1]) & (support > 0))
        line, keep = robust_plane(s_rows[rows_in], np.zeros(rows_in.size), profile[rows_in],
                                  min_sigma_m=leaf_size_m / 2)
        rows_in = rows_in[keep]
        weight = support[rows_in].astype(np.float64)
        period = tread_period(s_rows[rows_in], profile[rows_in], weight,
                              min_tread_m=steps.tread_m - leaf_size_m,
                              max_tread_m=steps.tread_m + leaf_size_m) or steps.tread_m
        steps = fit_steps(s_rows[rows_in], profile[rows_in], weight, min_tread_m=period - leaf_size_m / 2,
                          max_tread_m=period + leaf_size_m / 2, step_m=step_m)
    if steps is None or steps.riser_m <= 0:
        return None
    extent = flight_extent(s_rows, profile, steps, (float(core_s[0]), float(core_s[1])))
    if extent is None:
        return None
    k_first, k_last, flat_below, flat_above = extent
    first_tread = k_first + 1 if flat_below else k_first
    last_tread = k_last - 1 if flat_above else k_last
    # a "tread" at a storey's floor level is that floor, reached by the riser before it
    floors = np.array([st.floor_z_m for st in storeys], dtype=np.float64)
    tol = LEVEL_TOLERANCE_RISERS * steps.riser_m
    if last_tread > first_tread and np.any(np.abs(floors - steps.level(last_tread)) <= tol):
        last_tread -= 1
    if last_tread > first_tread and np.any(np.abs(floors - steps.level(first_tread)) <= tol):
        first_tread += 1
    n_risers = last_tread - first_tread + 2
    riser, tread = steps.riser_m, steps.tread_m
    bottom_z = float(steps.level(first_tread - 1))
    top_z = float(steps.level(last_tread + 1))
    # run extent from the first to the last riser, in cells of the run axis
    s_first = steps.phase_m + first_tread * tread
    s_last = steps.phase_m + (last_tread + 1) * tread
    x = np.sort(sign * np.array([s_first, s_last])) / leaf_size_m
    run_cells = (int(round(x[0])), int(round(x[1])))
    across = refine_across(height_m, plane, axis, run_cells, region_across,
                           max_grow_cells=round(ACROSS_GROWTH_M / leaf_size_m),
                           min_line_fill=cfg.min_line_fill, tolerance_m=OUTLIER_SIGMAS * plane.sigma_m)
    width = (across[1] - across[0]) * leaf_size_m
    box = _cell_box(axis, run_cells, across)
    if not (check_flight_limits(riser, tread, width, n_risers, leaf_size_m=leaf_size_m, cfg=cfg)
            and _plane_fits_stair(height_m, box, axis, sign, leaf_size_m, cfg)):
        return None
    beyond = max(1, round(tread / leaf_size_m))
    below_strip = (run_cells[0] - beyond, run_cells[0]) if sign > 0 else (run_cells[1], run_cells[1] + beyond)
    above_strip = (run_cells[1], run_cells[1] + beyond) if sign > 0 else (run_cells[0] - beyond, run_cells[0])
    # Leaves of the flight: q(s) is the pitch line through the nosings (a tread's level at its front, the next
    # level at its back); treads and risers lie within a riser below it, strings and waist deeper down.
    # One cell beyond the footprint on every side holds the end risers and the side faces of the steps.
    margin = cfg.surface_margin_m
    u_all, a_all = (ij[:, 0], ij[:, 1]) if axis == 0 else (ij[:, 1], ij[:, 0])
    near = np.flatnonzero((u_all >= run_cells[0] - 1) & (u_all < run_cells[1] + 1)
                          & (a_all >= across[0] - 1) & (a_all < across[1] + 1))
    u_leaf, a_leaf, z, free = u_all[near], a_all[near], z_m[near], available[near]
    q = steps.base_m + riser * (sign * (u_leaf + 0.5) * leaf_size_m - steps.phase_m) / tread
    on_surface = (z >= q - max(riser + margin, cfg.depth_below_nosing_m)) & (z <= q + margin)
    within = (z >= bottom_z - margin) & (z <= top_z + margin)
    # treads between the end floors that an earlier stage took (e.g. for a dropped ceiling at tread height)
    # are claimed back: an upward leaf on the step surface inside the footprint is a tread
    inside = (u_leaf >= run_cells[0]) & (u_leaf < run_cells[1]) & (a_leaf >= across[0]) & (a_leaf < across[1])
    taken_tread = (upward[near] & ~free & inside & (z >= q - riser - margin) & (z <= q + margin)
                   & (z > bottom_z + riser / 2) & (z < top_z - riser / 2))
    leaves = near[(on_surface & within & free) | taken_tread]
    return FlightFit(cells=box, leaves=leaves, direction=direction,
                     bottom=_end(bottom_z, flat_below, riser, storeys, band_storey),
                     top=_end(top_z, flat_above, riser, storeys, band_storey),
                     riser_m=riser, tread_m=tread, n_risers=n_risers,
                     end_strips=(_cell_box(axis, below_strip, across), _cell_box(axis, above_strip, across)))


def find_landings(flights: list[FlightFit], shape: tuple[int, int], ij: np.ndarray, z_m: np.ndarray,
                  upward: np.ndarray, available: np.ndarray, *, leaf_size_m: float,
                  cfg: StairConfig) -> list[LandingFit]:
    """Platforms the flights start or end on that are not storey floors: connected cells at the end's level.

    A flight end on a flat platform in the data, or on a storey flagged as a landing, seeds a connected
    component of cells with an upward-facing leaf within a third of a riser of that level, outside every
    flight; components larger than ``cfg.max_landing_area_m2`` are floors or mezzanines, not landings. Ends
    on the same platform share one landing. Its surface is stair even where the storey stage took it for
    floor (a landing is part of the staircase); of the leaves below it only available ones are.

    Parameters
    ----------
    flights : list of FlightFit
    shape : (int, int)
        Band grid shape.
    ij : (n, 2) int array, z_m : (n,) float array
        Cells and heights of all leaves of the band.
    upward : (n,) bool array
        Horizontal leaves and column tops.
    available : (n,) bool array
        Leaves no earlier stage claimed.
    """
    taken = np.zeros(shape, dtype=bool)
    for f in flights:
        i0, i1, j0, j1 = f.cells
        taken[i0:i1, j0:j1] = True
    max_cells = cfg.max_landing_area_m2 / leaf_size_m**2
    found: list[tuple[np.ndarray, set[int], float]] = []
    for index, f in enumerate(flights):
        for end, strip in ((f.bottom, f.end_strips[0]), (f.top, f.end_strips[1])):
            if not end[2]:
                continue
            near = upward & (np.abs(z_m - end[0]) <= max(f.riser_m / 3, leaf_size_m))
            flat = np.zeros(shape, dtype=bool)
            flat[ij[near, 0], ij[near, 1]] = True
            labels, _ = ndimage.label(flat & ~taken, structure=np.ones((3, 3)))
            i0, i1, j0, j1 = (max(v, 0) for v in strip)
            seeds = labels[i0:i1, j0:j1]
            seeds = seeds[seeds > 0]
            if seeds.size == 0:
                continue
            cells = labels == np.bincount(seeds).argmax()
            if cells.sum() > max_cells:
                continue
            for other in found:
                if (other[0] & cells).any():
                    other[0][:] |= cells
                    other[1].add(index)
                    break
            else:
                found.append((cells, {index}, end[0]))
    landings = []
    margin = cfg.surface_margin_m
    for cells, members, z_end in found:
        grown = ndimage.binary_dilation(cells)
        riser = max(flights[m].riser_m for m in members)
        on_cells = cells[ij[:, 0], ij[:, 1]]
        level = upward & on_cells & (np.abs(z_m - z_end) <= riser / 2)
        z = float(np.median(z_m[level])) if level.any() else z_end
        depth = max(riser + margin, cfg.depth_below_nosing_m)  # the platform's edge faces and structure
        band = grown[ij[:, 0], ij[:, 1]] & (z_m >= z - depth) & (z_m <= z + margin)
        # the platform's own surface is stair even where the storey stage called it floor
        surface = on_cells & (np.abs(z_m - z) <= riser / 2)
        leaves = np.flatnonzero((band & available) | surface)
        ii, jj = np.nonzero(cells)
        box = (int(ii.min()), int(ii.max()) + 1, int(jj.min()), int(jj.max()) + 1)
        landings.append(LandingFit(box, z, tuple(sorted(members)), leaves))
    return landings


def _plane_fits_stair(height_m: np.ndarray, box: tuple[int, int, int, int], axis: int, sign: int,
                      leaf_size_m: float, cfg: StairConfig) -> bool:
    """Thesis steps 8-11 on a flight's footprint: scaled-MAD outliers out, least-squares plane, pitch within
    the limits, tilt across near zero, Pearson |r| of height against run distance high enough."""
    i0, i1, j0, j1 = box
    sub = height_m[i0:i1, j0:j1]
    ci, cj = np.nonzero(np.isfinite(sub))
    if ci.size < MIN_REGION_CELLS:
        return False
    z = sub[ci, cj]
    plane, inliers = robust_plane(ci, cj, z, min_sigma_m=leaf_size_m / 2)
    along = sign * plane.coef[1 + axis] / leaf_size_m
    across = plane.coef[2 - axis] / leaf_size_m
    u = (ci, cj)[axis][inliers]
    if np.ptp(u) == 0 or np.ptp(z[inliers]) == 0:
        return False
    pitch = math.degrees(math.atan(along))
    return bool(cfg.min_pitch_deg <= pitch <= cfg.max_pitch_deg
                and abs(math.degrees(math.atan(across))) <= cfg.max_cross_slope_deg
                and abs(np.corrcoef(u, z[inliers])[0, 1]) >= cfg.min_abs_correlation)


def _row_median(window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median over axis 1 ignoring NaN, and the count of finite values; NaN where a row has none."""
    count = np.isfinite(window).sum(axis=1)
    ordered = np.sort(window, axis=1)  # NaN sort last
    rows = np.arange(window.shape[0])
    lo = ordered[rows, np.maximum(count - 1, 0) // 2]
    hi = ordered[rows, np.maximum(count, 1) // 2 - (count == 0)]
    return np.where(count > 0, (lo + hi) / 2, np.nan), count


def _snap(z: float, riser_m: float, storeys: tuple[Storey, ...],
          band_storey: int) -> tuple[float, int, bool]:
    """Floor height, number and landing flag of the storey within half a riser of ``z``, else ``z``, the
    band's storey and False."""
    if storeys:
        nearest = min(storeys, key=lambda s: abs(s.floor_z_m - z))
        if abs(nearest.floor_z_m - z) <= riser_m / 2:
            return float(nearest.floor_z_m), int(nearest.number), bool(nearest.landing)
    return z, band_storey, False


def _end(z: float, flat: bool, riser_m: float, storeys: tuple[Storey, ...],
         band_storey: int) -> tuple[float, int, bool]:
    """(z, storey number, on a platform): a storey flagged as landing, or flat in the data and no storey."""
    z_snapped, number, landing = _snap(z, riser_m, storeys, band_storey)
    snapped = z_snapped != z
    return z_snapped, number, landing or (flat and not snapped)


def _cell_box(run_axis: int, run: tuple[int, int], across: tuple[int, int]) -> tuple[int, int, int, int]:
    return (run[0], run[1], across[0], across[1]) if run_axis == 0 else (across[0], across[1], run[0], run[1])

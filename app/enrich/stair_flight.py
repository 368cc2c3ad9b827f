"""From one candidate region to an accepted stair flight (profile, steps, footprint, leaves).

Grids are those of one storey band (axis 0 = x, axis 1 = y); ``ij`` and ``z_m`` are the band's leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.config import StairConfig
from app.enrich.stair_filters import DIRECTIONS
from app.enrich.stair_fit import (
    LEVEL_TOLERANCE_RISERS,
    OUTLIER_SIGMAS,
    Plane,
    Steps,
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
    # the region's own plane only steers the profile; the stair limits are checked on the final footprint,
    # whose width the region (narrowed by smoothing and noise) may lack
    plane, _ = robust_plane(ci, cj, height_m[ci, cj], min_sigma_m=leaf_size_m / 2)
    if sign * plane.coef[1 + axis] <= 0:
        return None
    u, a = (ci, cj) if axis == 0 else (cj, ci)
    region_across = (int(a.min()), int(a.max()) + 1)
    s_rows, profile, support = _run_profile(height_m, plane, axis, sign, region_across, leaf_size_m)
    core = np.sort(sign * (np.array([u.min(), u.max()]) + 0.5) * leaf_size_m)
    fitted = _fit_profile(s_rows, profile, support, (float(core[0]), float(core[1])), leaf_size_m, cfg)
    if fitted is None:
        return None
    steps, (k_first, k_last, flat_below, flat_above) = fitted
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
    bottom_z, top_z = float(steps.level(first_tread - 1)), float(steps.level(last_tread + 1))
    # run extent from the first to the last riser, in cells of the run axis
    risers_s = steps.phase_m + np.array([first_tread, last_tread + 1]) * steps.tread_m
    x = np.sort(sign * risers_s) / leaf_size_m
    run_cells = (int(round(x[0])), int(round(x[1])))
    across = refine_across(height_m, plane, axis, run_cells, region_across,
                           max_grow_cells=round(ACROSS_GROWTH_M / leaf_size_m),
                           min_line_fill=cfg.min_line_fill, tolerance_m=OUTLIER_SIGMAS * plane.sigma_m)
    box = _cell_box(axis, run_cells, across)
    width = (across[1] - across[0]) * leaf_size_m
    if not (check_flight_limits(steps.riser_m, steps.tread_m, width, n_risers, leaf_size_m=leaf_size_m,
                                cfg=cfg) and _plane_fits_stair(height_m, box, axis, sign, leaf_size_m, cfg)):
        return None
    leaves = _flight_leaves(ij, z_m, upward, available, steps, axis, sign, run_cells, across,
                            (bottom_z, top_z), leaf_size_m, cfg)
    beyond = max(1, round(steps.tread_m / leaf_size_m))
    lower = (run_cells[0] - beyond, run_cells[0])
    upper = (run_cells[1], run_cells[1] + beyond)
    below_strip, above_strip = (lower, upper) if sign > 0 else (upper, lower)
    return FlightFit(cells=box, leaves=leaves, direction=direction,
                     bottom=_end(bottom_z, flat_below, steps.riser_m, storeys, band_storey),
                     top=_end(top_z, flat_above, steps.riser_m, storeys, band_storey),
                     riser_m=steps.riser_m, tread_m=steps.tread_m, n_risers=n_risers,
                     end_strips=(_cell_box(axis, below_strip, across), _cell_box(axis, above_strip, across)))


def _run_profile(height_m: np.ndarray, plane: Plane, axis: int, sign: int, across: tuple[int, int],
                 leaf_size_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median height per row across ``across`` over the whole band, in ascending order.

    The profile spans the whole band: a flight may reach beyond its region, and what lies beyond its ends
    tells whether it ends on a platform. Rows far off the region's plane (a slab edge, clutter) get no
    support, so they never steer the step fit.

    Returns
    -------
    s_m, profile_m, support : (rows,) arrays
        Distance along the ascent of each row [m], its median height [m] (NaN without data) and the number
        of cells behind it (0 for rows off the plane).
    """
    rows = np.arange(height_m.shape[axis])
    a0, a1 = across
    strip = height_m[rows, a0:a1] if axis == 0 else height_m[a0:a1, rows].T
    profile, support = _row_median(strip)
    centre = (a0 + a1 - 1) / 2
    on_plane = plane.at(rows, centre) if axis == 0 else plane.at(centre, rows)
    with np.errstate(invalid="ignore"):
        support = np.where(np.abs(profile - on_plane) <= OUTLIER_SIGMAS * plane.sigma_m, support, 0)
    order = np.argsort(sign * rows)
    return sign * (rows[order] + 0.5) * leaf_size_m, profile[order], support[order]


def _fit_profile(s_m: np.ndarray, profile_m: np.ndarray, support: np.ndarray, core: tuple[float, float],
                 leaf_size_m: float, cfg: StairConfig) -> tuple[Steps, tuple[int, int, bool, bool]] | None:
    """Tread (periodogram), then riser and phase (step fit) of the profile, and the flight's extent.

    A small region gives a rough model; it is refitted on the rows of the extent it reaches and the extent
    looked for again, so the tread length does not drift over a long flight.
    """
    use = (s_m >= core[0]) & (s_m <= core[1]) & (support > 0)
    found = tread_period(s_m[use], profile_m[use], support[use].astype(np.float64),
                         min_tread_m=cfg.min_tread_m / 2,
                         max_tread_m=cfg.max_tread_m + cfg.dimension_tolerance_m)
    if found is None:
        return None
    period = found
    step_m = min(0.005, leaf_size_m / 10)
    half_range = leaf_size_m
    result: tuple[Steps, tuple[int, int, bool, bool]] | None = None
    for refit in range(REFITS + 1):
        rows = np.flatnonzero(use)
        if refit:  # rows of the extent found so far, its outliers against the pitch line removed
            _, keep = robust_plane(s_m[rows], np.zeros(rows.size), profile_m[rows],
                                   min_sigma_m=leaf_size_m / 2)
            rows = rows[keep]
            period = tread_period(s_m[rows], profile_m[rows], support[rows].astype(np.float64),
                                  min_tread_m=period - leaf_size_m,
                                  max_tread_m=period + leaf_size_m) or period
            half_range = leaf_size_m / 2
        steps = fit_steps(s_m[rows], profile_m[rows], support[rows].astype(np.float64),
                          min_tread_m=period - half_range, max_tread_m=period + half_range, step_m=step_m)
        if steps is None or steps.riser_m <= 0:
            return None
        extent = flight_extent(s_m, profile_m, steps, core)
        if extent is None:
            return None
        result = (steps, extent)
        period = steps.tread_m
        span = steps.phase_m + np.array([extent[0], extent[1] + 1]) * steps.tread_m
        use = (s_m >= span[0]) & (s_m < span[1]) & (support > 0)
    return result


def _flight_leaves(ij: np.ndarray, z_m: np.ndarray, upward: np.ndarray, available: np.ndarray, steps: Steps,
                   axis: int, sign: int, run_cells: tuple[int, int], across: tuple[int, int],
                   ends_z: tuple[float, float], leaf_size_m: float, cfg: StairConfig) -> np.ndarray:
    """Indices of the band's leaves that belong to a flight.

    Up to the step surface (a tread's level, the next one within a cell of a riser) and down to the pitch
    line through the nosings minus the structure depth (risers, strings, waist); balusters and rails rise
    above the surface and stay obstacles. One cell beyond the footprint on every side holds the end risers
    and the side faces of the steps; at the bottom floor's level only the foot of the first riser is stair,
    not the floor beside or under the flight. Treads between the end floors that an earlier stage took (a
    dropped-ceiling peak at tread height) are claimed back: an upward leaf on the step surface inside the
    footprint is a tread.
    """
    bottom_z, top_z = ends_z
    riser, tread, margin = steps.riser_m, steps.tread_m, cfg.surface_margin_m
    u_all, a_all = (ij[:, 0], ij[:, 1]) if axis == 0 else (ij[:, 1], ij[:, 0])
    near = np.flatnonzero((u_all >= run_cells[0] - 1) & (u_all < run_cells[1] + 1)
                          & (a_all >= across[0] - 1) & (a_all < across[1] + 1))
    u, a, z, free = u_all[near], a_all[near], z_m[near], available[near]
    s = sign * (u + 0.5) * leaf_size_m
    k = steps.index(s)
    surface = steps.level(np.where(steps.phase_m + (k + 1) * tread - s <= leaf_size_m, k + 1, k))
    nosing_line = steps.base_m + riser * (s - steps.phase_m) / tread
    on_surface = (z >= nosing_line - max(riser + margin, cfg.depth_below_nosing_m)) & (z <= surface + margin)
    foot = run_cells[0] if sign > 0 else run_cells[1] - 1
    within = (z <= top_z + margin) & ((z > bottom_z + margin) | (np.abs(u - foot) <= 1))
    inside = (u >= run_cells[0]) & (u < run_cells[1]) & (a >= across[0]) & (a < across[1])
    taken_tread = (upward[near] & ~free & inside & (z >= nosing_line - riser - margin)
                   & (z <= surface + margin) & (z > bottom_z + riser / 2) & (z < top_z - riser / 2))
    return near[(on_surface & within & free) | taken_tread]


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

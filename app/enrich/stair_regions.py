"""Candidate regions of stair flights in one storey band: histograms, matched filters, smoothing, labels.

All grids are indexed ``[i, j]`` (axis 0 = x, axis 1 = y) in deepest-level cells.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from app.config import StairConfig
from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_VERTICAL
from app.enrich.stair_filters import (
    DIRECTIONS,
    column_grids,
    horizontal_response,
    local_slope,
    slope_response,
    vertical_response,
)
from app.enrich.stair_flight import MIN_REGION_CELLS

# The vertical response is floored here before the geometric mean: open risers give none at all.
VERTICAL_FLOOR = 0.5
SMOOTH_SIGMA_CELLS = 1.0
HORIZONTAL_BOX_M = 0.25
FLOOR_LEAVES = 1.5  # leaves this close above the band's floor are floor (the first tread is higher)
SURFACE_LEAVES = 2.5  # a noisy tread spans up to two leaves; a handrail 0.9 m above it is not the tread
HORIZONTAL_FULL_FRACTION = 0.5  # a box half full of horizontal leaves is full evidence (sparse scans)
PRECHECK_MARGIN_DEG = 10.0  # pitch slack of the pre-check: a bound region may hold some clutter too


def band_grids(ij: np.ndarray, z_m: np.ndarray, orientation: np.ndarray, available: np.ndarray,
               top: np.ndarray, floor_z_m: float, shape: tuple[int, int], leaf_size_m: float,
               cfg: StairConfig) -> dict:
    """Histograms, filter responses and per-direction candidate regions of one band.

    The "horizontal" histogram counts upward-facing leaves: available horizontal ones and the tops of columns
    (a sparse scan gives many tread leaves no reliable normal, but a tread is always the top of its column).
    Tops count whether or not an earlier stage labelled them: a dropped-ceiling peak at tread height must not
    cut a flight in two, and a landing the storey stage took for a floor still ends a flight; a ceiling is
    never a top (its slab's floor lies above it). Those at the band's floor are left out: floor seen under
    open stairs (or under low steps, where the storey stage finds no headroom and leaves it unlabelled) is
    not a tread. The vertical histogram counts available leaves only (walls are not risers).

    The vertical response only raises the combined score, so regions found with it set to 1 bound the final
    ones; only bound regions that pass a cheap plane pre-check get the vertical filter and the region fit,
    which keeps the stage fast on large cluttered floors (the ``vertical`` grid stays zero along an axis no
    such region needs).
    """
    above_floor = z_m > floor_z_m + FLOOR_LEAVES * leaf_size_m
    upward = ((orientation == ORIENT_HORIZONTAL) & available) | top
    hist_h, hist_v, height = column_grids(ij, z_m, upward & above_floor,
                                          (orientation == ORIENT_VERTICAL) & available, shape,
                                          surface_depth_m=SURFACE_LEAVES * leaf_size_m)
    horizontal = horizontal_response(hist_h, box_cells=max(1, round(HORIZONTAL_BOX_M / leaf_size_m)),
                                     full_fraction=HORIZONTAL_FULL_FRACTION)
    slope_x, slope_y = local_slope(height, sigma_cells=cfg.slope_window_m / leaf_size_m,
                                   leaf_size_m=leaf_size_m)
    slopes = {d: slope_response(slope_x, slope_y, d, min_pitch_deg=cfg.min_pitch_deg,
                                max_pitch_deg=cfg.max_pitch_deg) for d in DIRECTIONS}
    grids = {"height": height, "horizontal": horizontal, "vertical": np.zeros(shape),
             "slope": np.maximum.reduce(list(slopes.values())), "combined": np.zeros(shape),
             "regions": np.zeros(shape, dtype=np.int32), "candidates": []}
    periods = range(math.floor(cfg.min_tread_m / leaf_size_m), math.ceil(cfg.max_tread_m / leaf_size_m) + 1)
    width_cells = max(1, round(cfg.min_width_m / 2 / leaf_size_m))
    vertical_axis: dict[int, np.ndarray] = {}
    pad = 4 * math.ceil(SMOOTH_SIGMA_CELLS)
    for direction, (axis, _) in DIRECTIONS.items():
        bound = np.cbrt(horizontal * slopes[direction])
        bound_regions, _ = ndimage.label(_smoothed(bound) >= cfg.region_threshold)
        for bound_label, box in enumerate(ndimage.find_objects(bound_regions), start=1):
            if box is None or not _may_hold_flight(bound_regions[box] == bound_label, box, height, direction,
                                                   leaf_size_m, cfg):
                continue
            if axis not in vertical_axis:
                vertical_axis[axis] = vertical_response(hist_v, run_axis=axis, periods_cells=periods,
                                                        width_cells=width_cells)
                np.maximum(grids["vertical"], vertical_axis[axis], out=grids["vertical"])
            win = tuple(slice(max(b.start - pad, 0), min(b.stop + pad, n))
                        for b, n in zip(box, shape, strict=True))
            combined = bound[win] * np.cbrt(np.maximum(vertical_axis[axis][win], VERTICAL_FLOOR))
            own = bound_regions[win] == bound_label
            regions, _ = ndimage.label((_smoothed(combined) >= cfg.region_threshold) & own)
            np.maximum(grids["combined"][win], np.where(own, combined, 0.0), out=grids["combined"][win])
            for label, sub in enumerate(ndimage.find_objects(regions), start=1):
                if sub is None:
                    continue
                window = tuple(slice(s.start + w.start, s.stop + w.start)
                               for s, w in zip(sub, win, strict=True))
                grids["regions"][window][regions[sub] == label] = len(grids["candidates"]) + 1
                grids["candidates"].append((direction, window, regions[sub] == label))
    return grids


def _may_hold_flight(region: np.ndarray, box: tuple[slice, slice], height_m: np.ndarray, direction: str,
                     leaf_size_m: float, cfg: StairConfig) -> bool:
    """Cheap pre-check of a bound region before its vertical filter: enough cells, a box at least
    ``min_steps`` treads long and a quarter of a flight wide (noise can narrow the region; the fit widens it
    again), and over all its cells a least-squares plane rising along ``direction`` at about a stair pitch
    (furniture tops side by side give local slopes, not that)."""
    axis, sign = DIRECTIONS[direction]
    cells = region & np.isfinite(height_m[box])
    run_cells, across_cells = region.shape[axis], region.shape[1 - axis]
    if (cells.sum() < MIN_REGION_CELLS or run_cells * leaf_size_m < cfg.min_steps * cfg.min_tread_m
            or across_cells * leaf_size_m < cfg.min_width_m / 4):
        return False
    ci, cj = np.nonzero(cells)
    design = np.column_stack([np.ones(ci.size), ci, cj])
    coef = np.linalg.lstsq(design, height_m[box][cells], rcond=None)[0]
    along = sign * coef[1 + axis] / leaf_size_m
    across = abs(coef[2 - axis]) / leaf_size_m
    lo, hi, tilt = (math.tan(math.radians(a)) for a in (max(cfg.min_pitch_deg - PRECHECK_MARGIN_DEG, 1.0),
                                                         min(cfg.max_pitch_deg + PRECHECK_MARGIN_DEG, 89.0),
                                                         cfg.max_cross_slope_deg + PRECHECK_MARGIN_DEG))
    return bool(lo <= along <= hi and across <= tilt)


def _smoothed(response: np.ndarray) -> np.ndarray:
    """Gaussian smoothing that joins the cells of one flight into a region (thesis step 7)."""
    return ndimage.gaussian_filter(response, SMOOTH_SIGMA_CELLS, mode="constant")

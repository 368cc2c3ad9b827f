"""2D evidence for stair flights: column histograms, matched filters and local slopes (thesis 3.2.3).

All grids are indexed ``[i, j]`` (axis 0 = x, axis 1 = y) in deepest-level cells. The vertical matched filter
follows Bansal et al. (2011): rows of riser evidence alternating with empty rows at tread spacing. Because
open treads have no risers at all, a stair is also recognised from the height map of its horizontal leaves:
a Gaussian-weighted local plane fit gives every cell a slope, and a flight is where that slope points along
one axis at a stair pitch.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

#: the four ascent directions: (run axis, sign)
DIRECTIONS: dict[str, tuple[int, int]] = {"+x": (0, 1), "-x": (0, -1), "+y": (1, 1), "-y": (1, -1)}

# Fewest risers the vertical comb looks for at once (Bansal et al.: at least three steps).
COMB_TEETH = 3


def column_grids(ij: np.ndarray, z_m: np.ndarray, horizontal: np.ndarray, vertical: np.ndarray,
                 shape: tuple[int, int], *,
                 surface_depth_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2D histograms of horizontal and vertical leaves and the height of the lowest horizontal surface.

    The height of a column is the mean of its horizontal leaves within ``surface_depth_m`` of the lowest
    one: a tread with a handrail above it (or a noisy tread two leaves thick) is the tread.

    Parameters
    ----------
    ij : (n, 2) integer array
        Cell of each leaf in the grid (``0 <= ij < shape``).
    z_m : (n,) float array
        Height of each leaf centre [m].
    horizontal, vertical : (n,) bool arrays
        Orientation of each leaf.
    shape : (int, int)
        Grid shape.
    surface_depth_m : float
        Thickness of the lowest surface [m].

    Returns
    -------
    hist_h, hist_v : (nx, ny) float64 arrays
        Number of horizontal / vertical leaves above each cell.
    height_m : (nx, ny) float64 array
        Height of the lowest horizontal surface of each cell; NaN where there is none.

    Examples
    --------
    >>> ij = np.array([[0, 0], [0, 0], [0, 0], [1, 0]])
    >>> h, v, z = column_grids(ij, np.array([1.0, 1.1, 2.0, 5.0]), np.array([True, True, True, False]),
    ...                        np.array([False, False, False, True]), (2, 1), surface_depth_m=0.15)
    >>> h.ravel().tolist(), v.ravel().tolist(), np.round(z.ravel(), 6).tolist()
    ([3.0, 0.0], [0.0, 1.0], [1.05, nan])
    """
    flat = ij[:, 0].astype(np.int64) * shape[1] + ij[:, 1]
    size = shape[0] * shape[1]
    hist_h = np.bincount(flat[horizontal], minlength=size).astype(np.float64)
    hist_v = np.bincount(flat[vertical], minlength=size).astype(np.float64)
    lowest = np.full(size, np.inf)
    np.minimum.at(lowest, flat[horizontal], z_m[horizontal])
    surface = horizontal & (z_m <= lowest[flat] + surface_depth_m)
    count = np.bincount(flat[surface], minlength=size)
    sum_z = np.bincount(flat[surface], weights=z_m[surface], minlength=size)
    with np.errstate(invalid="ignore", divide="ignore"):
        height = np.where(count > 0, sum_z / count, np.nan)
    return hist_h.reshape(shape), hist_v.reshape(shape), height.reshape(shape)


def column_tops(ij: np.ndarray, z_m: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The highest leaf of every column: the top face of what stands there.

    A sparse scan leaves most tread leaves with too few neighbours for a horizontal normal, but a tread is
    still the top of its column (a handrail above an edge tread is an outlier the region fit removes).

    Parameters
    ----------
    ij : (n, 2) integer array
        Grid cell of each leaf.
    z_m : (n,) float array
        Height of each leaf [m].
    shape : (int, int)
        Grid shape.

    Returns
    -------
    (n,) bool array.

    Examples
    --------
    >>> column_tops(np.array([[0, 0], [0, 0], [1, 0]]), np.array([3.0, 4.0, 4.0]), (2, 1)).tolist()
    [False, True, True]
    """
    flat = ij[:, 0].astype(np.int64) * shape[1] + ij[:, 1]
    highest = np.full(shape[0] * shape[1], -np.inf)
    np.maximum.at(highest, flat, z_m)
    return z_m >= highest[flat]


def horizontal_response(hist_h: np.ndarray, *, box_cells: int, full_fraction: float) -> np.ndarray:
    """Box-car matched filter of the horizontal histogram: share of cells with a horizontal surface nearby.

    A sparse scan leaves many leaves of a tread empty or with an unreliable normal, so a box with
    ``full_fraction`` of its cells horizontal already scores 1.

    Returns
    -------
    (nx, ny) float64 array in [0, 1].

    Examples
    --------
    >>> horizontal_response(np.eye(4), box_cells=2, full_fraction=0.5)[1:, 1:].round(2).tolist()
    [[1.0, 0.5, 0.0], [0.5, 1.0, 0.5], [0.0, 0.5, 1.0]]
    """
    share = ndimage.uniform_filter((hist_h > 0).astype(np.float64), size=box_cells, mode="constant")
    return np.clip(share / full_fraction, 0.0, 1.0)


def vertical_response(hist_v: np.ndarray, *, run_axis: int, periods_cells: range,
                      width_cells: int) -> np.ndarray:
    """Alternating-rows matched filter of the vertical histogram along one axis, any phase, any period.

    A riser is a row (across the run) of cells with vertical leaves; a flight is such rows at tread spacing
    with empty rows between (Bansal et al. 2011). Rows are first averaged over ``width_cells`` across the run
    and widened to two (a riser on a cell boundary fills two rows). For every period ``p`` the kernel has
    ``COMB_TEETH`` positive rows ``p`` apart (weight 1/teeth each) and negative rows between them (weights
    summing to -1), so a perfect flight scores 1, a solid block of vertical leaves 0 and a single face a
    third; the score is then spread over the comb (any phase) and the best period kept.

    Parameters
    ----------
    hist_v : (nx, ny) array
        Vertical leaves per cell.
    run_axis : int
        0 for flights along x, 1 along y.
    periods_cells : range
        Tread spacings to try [cells].
    width_cells : int
        Across-run length of the filter block [cells].

    Returns
    -------
    (nx, ny) float64 array in [0, 1].
    """
    across = 1 - run_axis
    rows = ndimage.uniform_filter1d((hist_v > 0).astype(np.float64), size=width_cells, axis=across,
                                    mode="constant")
    tooth = ndimage.maximum_filter1d(rows, size=2, axis=run_axis, mode="constant")
    best = np.zeros_like(rows)
    for p in periods_cells:
        span = (COMB_TEETH - 1) * p + 1
        teeth = np.arange(COMB_TEETH) * p
        gaps = np.setdiff1d(np.arange(span), np.concatenate([teeth - 1, teeth, teeth + 1]))
        if gaps.size == 0 or span > rows.shape[run_axis]:
            continue  # treads under four cells leave no empty row between two-row teeth
        kernel = np.zeros(span)
        kernel[teeth] = 1.0 / COMB_TEETH
        kernel[gaps] = -1.0 / gaps.size
        # correlate1d centres the kernel; anchor it at its first tooth, then spread back over the comb
        score = ndimage.correlate1d(tooth, kernel, axis=run_axis, mode="constant", origin=-(span // 2))
        score = ndimage.maximum_filter1d(np.clip(score, 0.0, 1.0), size=span, axis=run_axis, mode="constant",
                                         origin=(span - 1) - span // 2)
        np.maximum(best, score, out=best)
    return best


def local_slope(height_m: np.ndarray, *, sigma_cells: float, leaf_size_m: float,
                min_support: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Slope of a Gaussian-weighted plane fitted around every cell of a height map with gaps.

    Normalised convolution of the weighted moments (all separable, so two 1D passes each); a fitted plane
    rather than a smoothed-height gradient keeps the slope right next to gaps and flight ends.

    Parameters
    ----------
    height_m : (nx, ny) float array
        Height per cell [m], NaN where unknown.
    sigma_cells : float
        Gaussian sigma of the window [cells].
    leaf_size_m : float
        Cell edge [m].
    min_support : float
        Fewest cells' worth of Gaussian weight (relative to a full window) for a fit.

    Returns
    -------
    slope_x, slope_y : (nx, ny) float64 arrays
        dz/dx and dz/dy [-]; NaN where the fit is undefined.

    Examples
    --------
    >>> i, j = np.meshgrid(np.arange(9), np.arange(9), indexing="ij")
    >>> sx, sy = local_slope(0.5 * i * 0.05 + 0.0 * j, sigma_cells=1.5, leaf_size_m=0.05)
    >>> round(float(sx[4, 4]), 6), round(float(sy[4, 4]), 6)
    (0.5, 0.0)
    """
    radius = max(1, math.ceil(3 * sigma_cells))
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * (offsets / sigma_cells) ** 2)
    kernels = (g, offsets * g, offsets**2 * g)
    known = np.isfinite(height_m)
    w = known.astype(np.float64)
    # relative heights keep the moment differences well conditioned
    base = float(np.nanmean(height_m)) if known.any() else 0.0
    wz = np.where(known, height_m - base, 0.0)

    def moment(a: np.ndarray, px: int, py: int) -> np.ndarray:
        out = ndimage.correlate1d(a, kernels[px], axis=0, mode="constant")
        return ndimage.correlate1d(out, kernels[py], axis=1, mode="constant")

    s_w = moment(w, 0, 0)
    enough = s_w >= min_support * g.sum() ** 2
    safe = np.where(enough, s_w, 1.0)
    mx, my, mz = moment(w, 1, 0) / safe, moment(w, 0, 1) / safe, moment(wz, 0, 0) / safe
    cxx = moment(w, 2, 0) / safe - mx * mx
    cyy = moment(w, 0, 2) / safe - my * my
    cxy = moment(w, 1, 1) / safe - mx * my
    cxz = moment(wz, 1, 0) / safe - mx * mz
    cyz = moment(wz, 0, 1) / safe - my * mz
    det = cxx * cyy - cxy * cxy
    defined = enough & (det > 1e-3 * sigma_cells**4)
    safe_det = np.where(defined, det, 1.0)
    slope_x = np.where(defined, (cyy * cxz - cxy * cyz) / safe_det / leaf_size_m, np.nan)
    slope_y = np.where(defined, (cxx * cyz - cxy * cxz) / safe_det / leaf_size_m, np.nan)
    return slope_x, slope_y


def slope_response(slope_x: np.ndarray, slope_y: np.ndarray, direction: str, *, min_pitch_deg: float,
                   max_pitch_deg: float, margin_deg: float = 5.0) -> np.ndarray:
    """1 where the local slope rises along ``direction`` at a stair pitch, mostly along that axis; else 0.

    The pitch limits are widened by ``margin_deg`` here because a local window is noisier than the fit over
    a whole region, which applies the exact limits later.

    Returns
    -------
    (nx, ny) float64 array of 0 and 1.
    """
    axis, sign = DIRECTIONS[direction]
    along = sign * (slope_x if axis == 0 else slope_y)
    across = slope_y if axis == 0 else slope_x
    lo = math.tan(math.radians(max(min_pitch_deg - margin_deg, 1.0)))
    hi = math.tan(math.radians(min(max_pitch_deg + margin_deg, 89.0)))
    with np.errstate(invalid="ignore"):
        ok = (along >= lo) & (along <= hi) & (np.abs(across) <= 0.5 * along)
    return ok.astype(np.float64)

"""Fitting one candidate region of the stair evidence: robust plane, footprint, step profile (thesis 3.2.3).

Everything here works on the 2D grids of one storey band (axis 0 = x, axis 1 = y, cells of the deepest
level) and on small per-region arrays; loops run over regions, never over leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.config import StairConfig

MAD_TO_SIGMA = 1.4826  # scaled MAD: sigma of a normal distribution
OUTLIER_SIGMAS = 3.0
ROBUST_ROUNDS = 3
LEVEL_TOLERANCE_RISERS = 1.0 / 3.0  # a profile row is on a step level within a third of a riser
PHASES = 24  # phases tried per tread length in the step-profile fit
MIN_PERIODICITY = 0.3  # share of the detrended profile's variance one period must explain to be steps


@dataclass(frozen=True)
class Plane:
    """``z = a + b * i + c * j`` over grid cells, with the robust residual spread."""

    coef: np.ndarray
    """(3,) float64: a [m], b and c [m per cell]."""
    sigma_m: float
    """Scaled MAD of the inlier residuals [m]."""

    def at(self, i: np.ndarray | float, j: np.ndarray | float) -> np.ndarray:
        return self.coef[0] + self.coef[1] * i + self.coef[2] * j


@dataclass(frozen=True)
class Steps:
    """A step function ``level(s) = base + riser * floor((s - phase) / tread)`` along the ascent [m]."""

    tread_m: float
    riser_m: float
    phase_m: float
    base_m: float

    def index(self, s_m: np.ndarray) -> np.ndarray:
        return np.floor((s_m - self.phase_m) / self.tread_m).astype(np.int64)

    def level(self, k: np.ndarray | int) -> np.ndarray:
        return self.base_m + self.riser_m * np.asarray(k, dtype=np.float64)


def robust_plane(i: np.ndarray, j: np.ndarray, z_m: np.ndarray, *,
                 min_sigma_m: float) -> tuple[Plane, np.ndarray]:
    """Least-squares plane with scaled-MAD outlier removal (handrails, clutter) repeated a few times.

    Parameters
    ----------
    i, j : (m,) arrays
        Cell coordinates.
    z_m : (m,) float array
        Cell heights [m].
    min_sigma_m : float
        Floor of the residual sigma, so that a perfect quantised staircase keeps all its cells.

    Returns
    -------
    plane : Plane
    inliers : (m,) bool array

    Examples
    --------
    >>> i = np.arange(10.0); z = 0.5 * i; z[3] = 9.0
    >>> plane, inl = robust_plane(i, np.zeros(10), z, min_sigma_m=0.01)
    >>> round(float(plane.coef[1]), 6), int(inl.sum())
    (0.5, 9)
    """
    design = np.column_stack([np.ones_like(z_m), i, j]).astype(np.float64)
    inliers = np.ones(z_m.shape[0], dtype=bool)
    coef = np.zeros(3)
    sigma = min_sigma_m
    for _ in range(ROBUST_ROUNDS):
        coef = np.linalg.lstsq(design[inliers], z_m[inliers], rcond=None)[0]
        residual = z_m - design @ coef
        spread = MAD_TO_SIGMA * np.median(np.abs(residual[inliers] - np.median(residual[inliers])))
        sigma = max(float(spread), min_sigma_m)
        new = np.abs(residual - np.median(residual[inliers])) <= OUTLIER_SIGMAS * sigma
        if new.sum() < 3 or np.array_equal(new, inliers):
            break
        inliers = new
    return Plane(coef, sigma), inliers


def prune_lines(region: np.ndarray, *, min_line_fill: float) -> np.ndarray:
    """Drop bounding-box rows and columns with few region cells (Manhattan assumption, thesis step 9).

    A row (column) is kept where its count of region cells is at least ``min_line_fill`` times that of the
    fullest row (column); the box then shrinks to the outermost kept lines.

    Returns
    -------
    (nx, ny) bool array: the region inside the pruned box.

    Examples
    --------
    >>> r = np.zeros((6, 6), bool); r[1:5, 1:5] = True; r[5, 1] = True
    >>> int(prune_lines(r, min_line_fill=0.5).sum())
    16
    """
    out = np.zeros_like(region)
    rows, cols = region.sum(axis=1), region.sum(axis=0)
    if rows.max(initial=0) == 0:
        return out
    keep_r = np.flatnonzero(rows >= min_line_fill * rows.max())
    keep_c = np.flatnonzero(cols >= min_line_fill * cols.max())
    box = (slice(keep_r[0], keep_r[-1] + 1), slice(keep_c[0], keep_c[-1] + 1))
    out[box] = region[box]
    return out


def refine_across(height_m: np.ndarray, plane: Plane, run_axis: int, run: tuple[int, int],
                  across: tuple[int, int], *, max_grow_cells: int, min_line_fill: float,
                  tolerance_m: float) -> tuple[int, int]:
    """Across-run extent of a flight: the contiguous lines, grown from the region's, that lie on its plane.

    The smoothing of the region evidence eats cells at the sides (most where two flights of a U-turn run
    side by side). A line along the run belongs to the flight where its share of on-plane cells reaches
    ``min_line_fill`` times the median share of the region's own lines; a single weak line between good
    ones (a sparse or noisy strip) does not cut the flight.

    Returns
    -------
    (first, stop) : cell range across the run (``stop`` exclusive).

    Examples
    --------
    >>> h = np.full((10, 12), np.nan); h[:, 2:9] = 1.0; h[::2, 5] = np.nan
    >>> refine_across(h, Plane(np.array([1.0, 0, 0]), 0.01), 0, (0, 10), (4, 7), max_grow_cells=4,
    ...               min_line_fill=0.5, tolerance_m=0.05)
    (2, 9)
    """
    if run[1] <= run[0]:
        return across  # no cell along the run: nothing to refine
    n_across = height_m.shape[1 - run_axis]
    lo, hi = max(across[0] - max_grow_cells, 0), min(across[1] + max_grow_cells, n_across)
    ru, ac = np.meshgrid(np.arange(run[0], run[1]), np.arange(lo, hi), indexing="ij")
    i, j = (ru, ac) if run_axis == 0 else (ac, ru)
    with np.errstate(invalid="ignore"):
        on_plane = np.abs(height_m[i, j] - plane.at(i, j)) <= tolerance_m
    fill = on_plane.mean(axis=0)
    own = fill[across[0] - lo:across[1] - lo]
    good = fill >= min_line_fill * float(np.median(own)) if own.size else np.zeros_like(fill, bool)
    good &= fill > 0
    good[1:-1] |= good[:-2] & good[2:]
    centre = min(max((across[0] + across[1]) // 2 - lo, 0), len(good) - 1)
    if not good[centre]:
        return across
    bad = np.flatnonzero(~good)
    below, above = bad[bad < centre], bad[bad > centre]
    first = int(below[-1]) + 1 if below.size else 0
    stop = int(above[0]) if above.size else len(good)
    # the outermost line of a flight is partly its string or rail: half the fill will do there
    edge = 0.5 * min_line_fill * float(np.median(own)) if own.size else np.inf
    if first > 0 and fill[first - 1] >= edge:
        first -= 1
    if stop < len(good) and fill[stop] >= edge:
        stop += 1
    return lo + first, lo + stop


def tread_period(s_m: np.ndarray, z_m: np.ndarray, weight: np.ndarray, *, min_tread_m: float,
                 max_tread_m: float) -> float | None:
    """Tread length as the strongest period of the detrended height profile (a periodogram).

    A noisy scan blurs each riser over a few rows, which makes a fine staircase (almost a ramp) fit the
    profile about as well as the true steps; the period of what remains after removing the pitch line does
    not depend on how sharp the risers are. The periodogram is evaluated at any period (not only whole rows,
    which a tread of 4.4 rows is not) and on the known rows only. A sawtooth has no power at twice its
    period, so a multiple of the tread never wins; its harmonics (half, a third) carry a quarter, a ninth of
    the power.

    Parameters
    ----------
    s_m, z_m, weight : (m,) float arrays
        Profile positions along the ascent [m], heights [m] and sample weights.
    min_tread_m, max_tread_m : float
        Range of periods looked at [m].

    Returns
    -------
    float or None
        The period [m], or None if the profile is too short or has no clear period (a ramp, a flat area): the
        best period must carry ``MIN_PERIODICITY`` of the detrended variance (a sawtooth's fundamental
        carries 6/pi² = 0.61).

    Examples
    --------
    >>> s = np.arange(0.025, 3.0, 0.05)
    >>> z = 0.18 * np.floor(s / 0.22) + np.random.default_rng(1).normal(0, 0.01, s.size)
    >>> round(tread_period(s, z, np.ones_like(s), min_tread_m=0.1, max_tread_m=0.45), 2)
    0.22
    >>> tread_period(s, 0.6 * s, np.ones_like(s), min_tread_m=0.1, max_tread_m=0.45) is None
    True
    """
    if s_m.size < 4:
        return None
    spacing = float(np.median(np.diff(s_m)))
    w = weight / weight.sum()
    slope, offset = np.polyfit(s_m, z_m, 1, w=np.sqrt(w))
    x = z_m - (slope * s_m + offset)
    x -= (w * x).sum()
    variance = float((w * x * x).sum())
    longest = min(max_tread_m, (s_m[-1] - s_m[0]) / 2)
    periods = np.arange(max(min_tread_m, 2.5 * spacing), longest, spacing / 20)
    if periods.size < 2 or variance <= 1e-12:
        return None
    phase = 2 * np.pi * s_m[None, :] / periods[:, None]
    # least-squares sine fit at each period: the share of variance it explains
    c, sn = np.cos(phase), np.sin(phase)
    cc, ss, cs = (w * c * c).sum(1), (w * sn * sn).sum(1), (w * c * sn).sum(1)
    cx, sx = (w * c * x).sum(1), (w * sn * x).sum(1)
    det = np.maximum(cc * ss - cs * cs, 1e-12)
    explained = (ss * cx * cx - 2 * cs * cx * sx + cc * sx * sx) / det / variance
    best = int(np.argmax(explained))
    if explained[best] < MIN_PERIODICITY:
        return None
    return float(periods[best])


def fit_steps(s_m: np.ndarray, z_m: np.ndarray, weight: np.ndarray, *, min_tread_m: float,
              max_tread_m: float, step_m: float) -> Steps | None:
    """Best step function for an ascending height profile: grid over tread and phase, riser by least squares.

    For each (tread, phase) the model ``base + riser * k(s)`` is linear in base and riser, so both follow in
    closed form; the pair with the smallest weighted squared error wins. Over a narrow range of treads (around
    :func:`tread_period`) this pins tread, phase and riser down.

    Parameters
    ----------
    s_m : (m,) float array
        Distance along the ascent of each profile sample [m].
    z_m : (m,) float array
        Height of each sample [m].
    weight : (m,) float array
        Weight of each sample (e.g. cells behind it).
    min_tread_m, max_tread_m, step_m : float
        Search range and resolution of the tread [m].

    Returns
    -------
    Steps or None if no tread in range gives at least two levels.

    Examples
    --------
    >>> s = np.arange(0.025, 2.0, 0.05)
    >>> st = fit_steps(s, 0.18 * np.floor((s - 0.1) / 0.3), np.ones_like(s), min_tread_m=0.1,
    ...                max_tread_m=0.45, step_m=0.005)
    >>> abs(st.tread_m - 0.3) < 0.01, round(st.riser_m, 3)
    (True, 0.18)
    """
    treads = np.arange(min_tread_m, max_tread_m + step_m / 2, step_m)
    if s_m.size < 3 or treads.size == 0:
        return None
    fractions = np.arange(PHASES) / PHASES
    tread = np.repeat(treads, PHASES)[:, None]
    phase = (np.tile(fractions, treads.size)[:, None]) * tread
    k = np.floor((s_m[None, :] - phase) / tread)
    w = weight[None, :] / weight.sum()
    mk, mz = (w * k).sum(axis=1, keepdims=True), (w * z_m[None, :]).sum(axis=1, keepdims=True)
    var_k = (w * (k - mk) ** 2).sum(axis=1, keepdims=True)
    cov = (w * (k - mk) * (z_m[None, :] - mz)).sum(axis=1, keepdims=True)
    ok = var_k > 1e-9
    riser = np.where(ok, cov / np.where(ok, var_k, 1.0), 0.0)
    base = mz - riser * mk
    sse = (w * (z_m[None, :] - base - riser * k) ** 2).sum(axis=1)
    sse[~ok[:, 0]] = np.inf
    best = int(np.argmin(sse))
    if not math.isfinite(sse[best]):
        return None
    return Steps(float(tread[best, 0]), float(riser[best, 0]), float(phase[best, 0]), float(base[best, 0]))


def flight_extent(s_m: np.ndarray, profile_m: np.ndarray, steps: Steps,
                  core: tuple[float, float]) -> tuple[int, int, bool, bool] | None:
    """Treads of a flight along its profile and whether it starts or ends on a flat platform.

    Starting from the treads inside ``core`` (the candidate region's run extent), the flight extends over
    neighbouring tread intervals whose profile rows sit on the step level; one weak interval (occluded or
    noisy) between good ones does not end it, two do. Beyond the last tread, rows continuing at the *same*
    level mean a platform (landing or floor) at that level rather than a tread.

    Parameters
    ----------
    s_m : (m,) float array
        Row positions along the ascent [m], increasing.
    profile_m : (m,) float array
        Median height per row [m], NaN without data.
    steps : Steps
    core : (float, float)
        Run extent of the candidate region [m].

    Returns
    -------
    (k_first, k_last, flat_below, flat_above) or None
        First and last tread index of the flight; ``flat_below`` if level ``k_first`` continues downhill
        (the flight starts on a platform at that level, which is then not a tread), likewise ``flat_above``.

    Examples
    --------
    >>> s = np.arange(0.025, 3.0, 0.05)
    >>> st = Steps(tread_m=0.25, riser_m=0.2, phase_m=0.0, base_m=0.0)
    >>> z = st.level(np.minimum(st.index(s), 7)).astype(float)  # 7 treads, then a landing at level 7
    >>> z[(s > 0.5) & (s < 0.75)] = np.nan  # one occluded tread
    >>> flight_extent(s, z, st, (1.0, 1.5))
    (0, 7, False, True)
    """
    k = steps.index(s_m)
    tol = LEVEL_TOLERANCE_RISERS * abs(steps.riser_m)
    known = np.isfinite(profile_m)
    k0 = int(k.min())
    kk = k - k0
    size = int(kk.max()) + 1
    rows = np.bincount(kk[known], minlength=size)
    with np.errstate(invalid="ignore"):
        on_level = known & (np.abs(profile_m - steps.level(k)) <= tol)
    matched = np.bincount(kk[on_level], minlength=size)
    # a tread (or platform) must fill most of its interval: one row at a riser or a corner is neither
    rows_per_tread = steps.tread_m / float(np.median(np.diff(s_m))) if s_m.size > 1 else 1.0
    min_rows = max(2.0, 0.5 * rows_per_tread)
    tread_ok = (matched >= min_rows) & (2 * matched >= rows)
    inside = (s_m >= core[0]) & (s_m <= core[1])
    core_k = np.unique(kk[inside & on_level])
    core_k = core_k[tread_ok[core_k]]
    if core_k.size == 0:
        return None
    start = int(core_k[core_k.size // 2])
    # two weak intervals in a row end the flight; a single one between good treads is bridged
    weak = ~tread_ok
    stop_here = np.flatnonzero(weak[:-1] & weak[1:])
    below, above = stop_here[stop_here < start], stop_here[stop_here > start]
    first = int(below[-1]) + 2 if below.size else 0
    last = int(above[0]) - 1 if above.size else size - 1
    while not tread_ok[first]:
        first += 1
    while not tread_ok[last]:
        last -= 1

    def continues(kk_next: int, kk_level: int) -> bool:
        if not 0 <= kk_next < size:
            return False
        sel = known & (kk == kk_next)
        with np.errstate(invalid="ignore"):
            flat = np.abs(profile_m[sel] - steps.level(kk_level + k0)) <= tol
        return int(flat.sum()) >= min_rows and 2 * int(flat.sum()) >= int(sel.sum())

    return first + k0, last + k0, continues(first - 1, first), continues(last + 1, last)


def check_flight_limits(riser_m: float, tread_m: float, width_m: float, n_risers: int, *,
                        leaf_size_m: float, cfg: StairConfig) -> bool:
    """Bouwbesluit-style limits with slack for leaf quantisation: riser, tread, width and step count."""
    tol = cfg.dimension_tolerance_m
    return bool(0 < riser_m <= cfg.max_riser_m + tol and tread_m >= cfg.min_tread_m - tol
                and width_m >= cfg.min_width_m - max(tol, leaf_size_m) and n_risers >= cfg.min_steps)

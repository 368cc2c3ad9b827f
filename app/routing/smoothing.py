"""Line-of-sight string pulling on the clearance rasters: straight legs where the body fits.

Graph paths run through node centres; pulling them taut on the leaf-resolution rasters (every half cell
walkable, with clearance and headroom for the body, no step above the actor's, no closure touched) makes
them as short as the space allows.
"""

from __future__ import annotations

import math

import numpy as np

from app.graph.types import NavGraph
from app.profiles import ActorProfile
from app.routing.closures import Closure, closed_mask

#: sliding passes and bisection steps that move pulled vertices onto the taut line
TIGHTEN_PASSES = 1
TIGHTEN_STEPS = 4
#: gallop steps of string pulling whose sight lines are tested in one batch
GALLOP_BATCH = 3


class Sight:
    """Sight lines on one graph's clearance rasters; caches where each profile fits on each layer."""

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self._fit_cache: dict[tuple[ActorProfile, int], np.ndarray] = {}
        self._flat_cache: dict[tuple[ActorProfile, int, str], tuple[np.ndarray, ...]] = {}

    def fits(self, raster_id: int, profile: ActorProfile) -> np.ndarray:
        """(nx, ny) bool cells of a layer where ``profile`` fits (cached per profile and layer)."""
        key = (profile, raster_id)
        if key not in self._fit_cache:
            raster, eps = self.graph.clearance_rasters[raster_id], 1e-6
            self._fit_cache[key] = (
                np.isfinite(raster.surface_z_m)
                & (raster.clearance_m >= profile.radius_m - eps)
                & (raster.headroom_m >= profile.height_m - eps)
            )
        return self._fit_cache[key]

    def fits_at(self, raster_id: int, xy: np.ndarray, profile: ActorProfile) -> bool:
        """Whether ``profile`` fits on the layer's raster cell under ``xy`` (2,): walkable, clearance at
        least width / 2, headroom at least the height. False off the raster."""
        raster = self.graph.clearance_rasters[raster_id]
        i, j = np.floor((np.asarray(xy)[:2] - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        inside = 0 <= i < raster.shape[0] and 0 <= j < raster.shape[1]
        return bool(inside and self.fits(raster_id, profile)[i, j])

    def nearest_fits(
        self, raster_id: int, xy: np.ndarray, profile: ActorProfile, within_m: float
    ) -> np.ndarray:
        """(m, 2) centres of the layer's cells where ``profile`` fits within ``within_m`` of ``xy`` (2,),
        nearest first (a point the body does not fit at moves no farther than it must)."""
        raster = self.graph.clearance_rasters[raster_id]
        lo = np.floor((np.asarray(xy)[:2] - within_m - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        hi = np.ceil((np.asarray(xy)[:2] + within_m - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        lo, hi = np.maximum(lo, 0), np.minimum(hi, raster.shape)
        ix, iy = np.nonzero(self.fits(raster_id, profile)[lo[0] : hi[0], lo[1] : hi[1]])
        centres = raster.origin_xy_m + (np.column_stack([ix + lo[0], iy + lo[1]]) + 0.5) * raster.cell_m
        distance = np.linalg.norm(centres - np.asarray(xy)[:2], axis=1)
        order = np.argsort(distance, kind="stable")
        return centres[order[distance[order] <= within_m]]

    def on_surface(self, raster_id: int, xy: np.ndarray, fallback_z: float) -> np.ndarray:
        """(3,) point at ``xy`` on the layer's walking surface (``fallback_z`` off the raster)."""
        raster = self.graph.clearance_rasters[raster_id]
        i, j = np.floor((xy - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        inside = 0 <= i < raster.shape[0] and 0 <= j < raster.shape[1]
        z = float(raster.surface_z_m[i, j]) if inside else math.nan
        return np.array([xy[0], xy[1], z if math.isfinite(z) else fallback_z])

    def on_surface_many(self, raster_id: int, xy: np.ndarray, fallback_z: float) -> np.ndarray:
        """(m, 3) points at ``xy`` (m, 2) on the layer's walking surface (``fallback_z`` off the raster)."""
        raster = self.graph.clearance_rasters[raster_id]
        ij = np.floor((xy - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < np.asarray(raster.shape)), axis=1)
        ij = np.where(inside[:, None], ij, 0)
        z = np.where(inside, raster.surface_z_m[ij[:, 0], ij[:, 1]], np.nan)
        return np.column_stack([xy, np.where(np.isfinite(z), z, fallback_z)])

    def line_of_sight(
        self,
        raster_id: int,
        a: np.ndarray,
        b: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> float | None:
        """Minimum clearance along the straight line a-b if the actor fits all along it, else None."""
        seen = self.sight_lines(raster_id, np.asarray(a)[None], np.asarray(b)[None], profile, closures)[0]
        return None if math.isnan(seen) else float(seen)

    def sight_lines(
        self,
        raster_id: int,
        a: np.ndarray,
        b: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> np.ndarray:
        """(m,) float64 minimum clearance along each straight line ``a[i]``-``b[i]`` ((m, 2+) float64), NaN
        where the actor does not fit all along it.

        Samples every half cell: each must be walkable with clearance and headroom for the body, the surface
        may not jump by more than the actor's step between samples, and the body may not touch a closure.
        All lines are sampled in one go (a per-line call costs more in overhead than in sampling).
        """
        raster = self.graph.clearance_rasters[raster_id]
        fit, surface_z, clearance_m = self._flat(raster_id, profile)
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        result = np.full(len(a), np.nan)
        # a straight line leaves the box of its cells only at its ends: lines off the raster fail there
        delta = b[:, :2] - a[:, :2]
        ends = np.floor((np.stack([a[:, :2], a[:, :2] + delta]) - raster.origin_xy_m) / raster.cell_m)
        inside = ((ends >= 0) & (ends < raster.shape)).all(axis=(0, 2))
        lines = np.flatnonzero(inside)
        if len(lines) == 0:
            return result
        if len(lines) < len(a):
            a, delta = a[lines], delta[lines]
        n = np.maximum(
            2, np.ceil(np.hypot(delta[:, 0], delta[:, 1]) / (raster.cell_m / 2)).astype(np.int64) + 1
        )
        first = np.zeros(len(n), np.int64)
        np.cumsum(n[:-1], out=first[1:])
        line = np.repeat(np.arange(len(n)), n)
        t = (np.arange(len(line)) - first[line]) / (n - 1)[line]
        xy = a[line, :2] + t[:, None] * delta[line]
        ix, iy = np.floor((xy - raster.origin_xy_m) / raster.cell_m).astype(np.int64).T
        x, y = xy[:, 0], xy[:, 1]
        cell = ix * raster.shape[1] + iy
        ok = np.logical_and.reduceat(fit.take(cell), first)
        if not ok.any():
            return result
        surface = surface_z.take(cell)
        jump = np.zeros(len(cell), bool)  # between a sample and the next one of the same line
        jump[:-1] = np.abs(np.diff(surface)) > profile.max_step_m + 1e-6
        jump[first + n - 1] = False
        ok &= ~np.logical_or.reduceat(jump, first)
        if closures:
            touched = closed_mask(
                np.column_stack([x, y, surface]),
                np.zeros(len(x)),
                closures,
                radius_m=profile.radius_m,
                height_m=profile.height_m,
            )
            ok &= ~np.logical_or.reduceat(touched, first)
        result[lines] = np.where(ok, np.minimum.reduceat(clearance_m.take(cell), first), np.nan)
        return result

    def _flat(self, raster_id: int, profile: ActorProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raveled fit mask, surface height and clearance of a layer (sight lines index them flat)."""
        key = (profile, raster_id, "flat")
        if key not in self._flat_cache:
            raster = self.graph.clearance_rasters[raster_id]
            self._flat_cache[key] = (
                self.fits(raster_id, profile).ravel(),
                np.ascontiguousarray(raster.surface_z_m).ravel(),
                np.ascontiguousarray(raster.clearance_m, np.float64).ravel(),
            )
        mask, surface, clearance = self._flat_cache[key]
        return mask, surface, clearance


def drop_collinear(xyz: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """Indices of the vertices to keep: a vertex on the straight line between its neighbours on one layer
    goes, since the line of sight past it is the same two legs. Graph paths on a leaf grid are mostly such
    runs, so string pulling then tests far fewer sight lines."""
    if len(xyz) < 3:
        return np.arange(len(xyz))
    d0, d1 = xyz[1:-1] - xyz[:-2], xyz[2:] - xyz[1:-1]
    cross = np.linalg.norm(np.cross(d0, d1), axis=1)
    scale = np.linalg.norm(d0, axis=1) * np.linalg.norm(d1, axis=1)
    straight = (cross <= 1e-9 * np.maximum(scale, 1e-12)) & (np.einsum("ij,ij->i", d0, d1) > 0)
    straight &= (layer[:-2] == layer[1:-1]) & (layer[1:-1] == layer[2:])
    return np.flatnonzero(np.concatenate([[True], ~straight, [True]]))


def pull_string(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    leg_clearance: np.ndarray,
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> tuple[np.ndarray, list[float]]:
    """Greedy line-of-sight shortcuts within each run of vertices on one layer.

    ``leg_clearance`` (k - 1,) bounds each leg between consecutive vertices (kept when no shortcut is seen).
    From each kept vertex the farthest visible vertex of the run is found by galloping (1, 2, 4, ...
    ahead) and then bisecting, so a path of k vertices costs O(log k) sight lines per kept vertex; the
    gallop's lines are tested in one batch, and so are the bisection's when there are few.
    Returns the indices of the vertices kept and the minimum clearance of every kept segment.
    """
    run_end = np.empty(len(layer), np.int64)  # last index of the run of equal layers holding each vertex
    breaks = np.flatnonzero(np.diff(layer) != 0)
    run_end[:] = np.append(breaks, len(layer) - 1)[np.searchsorted(breaks, np.arange(len(layer)))]
    keep, clearance = [0], []
    i = 0
    while i < len(layer) - 1:
        end = int(run_end[i])

        def seen(j: np.ndarray, i: int = i) -> np.ndarray:
            return sight.sight_lines(
                int(layer[i]), np.repeat(xyz[i : i + 1], len(j), 0), xyz[j], profile, closures
            )

        # gallop: i + 2, i + 4, i + 8, ... while seen (a few per batch: the long lines past the first
        # blocked one are not worth sampling); then bisect two levels per batch
        ahead = i + 2 ** np.arange(1, max(1, int(np.log2(max(end - i, 1)))) + 2)
        ahead = ahead[ahead <= end]
        last, best, p = i + 1, float(leg_clearance[i]), 0
        for chunk in range(0, len(ahead), GALLOP_BATCH):
            gallop = seen(ahead[chunk : chunk + GALLOP_BATCH])
            blocked = np.flatnonzero(np.isnan(gallop))
            ok = int(blocked[0]) if len(blocked) else len(gallop)
            if ok:
                last, best, p = int(ahead[chunk + ok - 1]), float(gallop[ok - 1]), chunk + ok
            if len(blocked):
                break
        step = 2**p // 2
        known: dict[int, float] = {}
        while step >= 1:
            j = last + step
            if j <= end:
                if j not in known:
                    ask = np.array([j, last + step // 2, j + step // 2]) if step > 1 else np.array([j])
                    ask = ask[(ask <= end) & (ask > last)]
                    known.update(zip(ask.tolist(), seen(ask).tolist(), strict=True))
                if not math.isnan(known[j]):
                    last, best = j, known[j]
            step //= 2
        keep.append(last)
        clearance.append(best)
        i = last
    return np.asarray(keep), clearance


def tighten(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    clearance: list[float],
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> list[float]:
    """Slide each inner vertex (in place) towards the chord of its neighbours while both sight lines hold.

    Pulled vertices sit on node centres, which near a corner may lie a cell or a large node away from
    the taut line; bisecting along the move puts them where the body just clears the corner. The chord
    is tried first (it drops the vertex); when blocked, the bisection tests two of its levels per batch.
    """
    for _ in range(TIGHTEN_PASSES):
        for k in range(1, len(xyz) - 1):
            if not layer[k - 1] == layer[k] == layer[k + 1]:
                continue
            a, v, b = xyz[k - 1], xyz[k].copy(), xyz[k + 1]
            chord = b[:2] - a[:2]
            t = np.clip(np.dot(v[:2] - a[:2], chord) / max(float(np.dot(chord, chord)), 1e-12), 0.0, 1.0)
            move = (v, a[:2] + t * chord - v[:2])
            best: tuple[np.ndarray, float, float] | None = _moved(
                sight, int(layer[k]), (a, b), move, np.array([1.0]), profile, closures
            )[0]
            assert best is not None
            if np.isnan(best[1]) or np.isnan(best[2]):
                known: dict[float, tuple[np.ndarray, float, float]] = {}
                lo, hi, best = 0.0, 1.0, None
                for step in range(TIGHTEN_STEPS):
                    mid = (lo + hi) / 2
                    if mid not in known:  # the midpoint and both midpoints it may go on to
                        ask = np.array([mid, mid - (hi - lo) / 4, mid + (hi - lo) / 4])
                        ask = ask[: 1 if step == TIGHTEN_STEPS - 1 else 3]
                        got = _moved(sight, int(layer[k]), (a, b), move, ask, profile, closures)
                        known.update(zip(ask.tolist(), got, strict=True))
                    if np.isnan(known[mid][1]) or np.isnan(known[mid][2]):
                        hi = mid
                    else:
                        lo, best = mid, known[mid]
                if best is None:
                    continue
            xyz[k], clearance[k - 1], clearance[k] = best[0], float(best[1]), float(best[2])
    return clearance


def _moved(
    sight: Sight,
    raster_id: int,
    ends: tuple[np.ndarray, np.ndarray],
    move: tuple[np.ndarray, np.ndarray],
    fractions: np.ndarray,
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> list[tuple[np.ndarray, float, float]]:
    """Candidates ``v + f * by`` for the (f,) ``fractions`` of ``move = (v, by)`` (v (3,) vertex, by (2,)),
    put on the walking surface, each with the clearance of its sight lines from ``ends[0]`` and to
    ``ends[1]`` (NaN where blocked); all sight lines in one batch."""
    (a, b), (v, by) = ends, move
    at = sight.on_surface_many(raster_id, v[:2] + fractions[:, None] * by, float(v[2]))
    m = len(at)
    seen = sight.sight_lines(
        raster_id,
        np.concatenate([np.repeat(a[None], m, 0), at]),
        np.concatenate([at, np.repeat(b[None], m, 0)]),
        profile,
        closures,
    )
    return [(at[q], float(seen[q]), float(seen[m + q])) for q in range(m)]

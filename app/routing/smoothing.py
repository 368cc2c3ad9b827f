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


class Sight:
    """Sight lines on one graph's clearance rasters; caches where each profile fits on each layer."""

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self._fit_cache: dict[tuple[ActorProfile, int], np.ndarray] = {}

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

    def line_of_sight(
        self,
        raster_id: int,
        a: np.ndarray,
        b: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> float | None:
        """Minimum clearance along the straight line a-b if the actor fits all along it, else None.

        Samples every half cell: each must be walkable with clearance and headroom for the body, the surface
        may not jump by more than the actor's step between samples, and the body may not touch a closure.
        """
        raster = self.graph.clearance_rasters[raster_id]
        n = max(2, int(math.ceil(math.dist(a[:2], b[:2]) / (raster.cell_m / 2))) + 1)
        t = np.arange(n) / (n - 1)
        x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        ix = np.floor((x - raster.origin_xy_m[0]) / raster.cell_m).astype(np.int64)
        iy = np.floor((y - raster.origin_xy_m[1]) / raster.cell_m).astype(np.int64)
        if (
            min(ix[0], ix[-1], iy[0], iy[-1]) < 0
            or max(ix[0], ix[-1]) >= raster.shape[0]
            or max(iy[0], iy[-1]) >= raster.shape[1]
        ):
            return None  # a straight line leaves the box of its cells only at its ends
        if not self.fits(raster_id, profile)[ix, iy].all():
            return None
        surface = raster.surface_z_m[ix, iy]
        if np.abs(np.diff(surface)).max(initial=0.0) > profile.max_step_m + 1e-6:
            return None
        if (
            closures
            and closed_mask(
                np.column_stack([x, y, surface]),
                np.zeros(n),
                closures,
                radius_m=profile.radius_m,
                height_m=profile.height_m,
            ).any()
        ):
            return None
        return float(raster.clearance_m[ix, iy].min())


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
    ahead) and then bisecting, so a path of k vertices costs O(log k) sight lines per kept vertex.
    Returns the indices of the vertices kept and the minimum clearance of every kept segment.
    """
    run_end = np.empty(len(layer), np.int64)  # last index of the run of equal layers holding each vertex
    breaks = np.flatnonzero(np.diff(layer) != 0)
    run_end[:] = np.append(breaks, len(layer) - 1)[np.searchsorted(breaks, np.arange(len(layer)))]
    keep, clearance = [0], []
    i = 0
    while i < len(layer) - 1:
        best_j, best = i + 1, float(leg_clearance[i])

        def seen(j: int, i: int = i) -> float | None:
            return sight.line_of_sight(int(layer[i]), xyz[i], xyz[j], profile, closures)

        last, step = i + 1, 1
        while last + step <= run_end[i] and (c := seen(last + step)) is not None:
            last, best_j, best, step = last + step, last + step, c, step * 2
        step //= 2
        while step >= 1:
            if last + step <= run_end[i] and (c := seen(last + step)) is not None:
                last, best_j, best = last + step, last + step, c
            step //= 2
        keep.append(best_j)
        clearance.append(best)
        i = best_j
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
    the taut line; bisecting along the move puts them where the body just clears the corner.
    """
    for _ in range(TIGHTEN_PASSES):
        for k in range(1, len(xyz) - 1):
            if not layer[k - 1] == layer[k] == layer[k + 1]:
                continue
            a, v, b = xyz[k - 1], xyz[k].copy(), xyz[k + 1]
            chord = b[:2] - a[:2]
            t = np.clip(np.dot(v[:2] - a[:2], chord) / max(float(np.dot(chord, chord)), 1e-12), 0.0, 1.0)
            target = a[:2] + t * chord
            lo, hi = 0.0, 1.0
            for step in range(TIGHTEN_STEPS + 1):
                mid = 1.0 if step == 0 else (lo + hi) / 2  # the chord itself first: drops the vertex
                candidate = sight.on_surface(int(layer[k]), v[:2] + mid * (target - v[:2]), v[2])
                seen_a = sight.line_of_sight(int(layer[k]), a, candidate, profile, closures)
                seen_b = (
                    None
                    if seen_a is None
                    else sight.line_of_sight(int(layer[k]), candidate, b, profile, closures)
                )
                if seen_a is None or seen_b is None:
                    hi = mid
                    continue
                lo, xyz[k], clearance[k - 1], clearance[k] = mid, candidate, seen_a, seen_b
                if mid == 1.0:
                    break
    return clearance

"""Sight lines on a graph's clearance rasters: where an actor fits along a straight line.

Every layer's raster of one profile is kept raveled in one stacked array, so a single call tests lines on any
mix of layers: string pulling and tightening batch the lines of all the route's layers together. A call
costs far more in fixed numpy overhead than per sample (measured ~5:1 on a 200-pair benchmark), so callers
batch many lines per call rather than testing few short ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.graph.types import NavGraph
from app.profiles import ActorProfile
from app.routing.closures import Closure, closed_mask


@dataclass(frozen=True)
class Stack:
    """All layers' rasters of one profile raveled end to end; per layer its offset, shape and origin."""

    fit: np.ndarray  # (cells,) bool walkable with clearance and headroom for the profile
    surface_z_m: np.ndarray  # (cells,) float64 (NaN off the walking surface)
    clearance_m: np.ndarray  # (cells,) float64
    offset: np.ndarray  # (layers,) int64 first cell of each layer
    shape: np.ndarray  # (layers, 2) int64
    origin_xy_m: np.ndarray  # (layers, 2) float64
    cell_m: np.ndarray  # (layers,) float64


class Sight:
    """Sight lines on one graph's clearance rasters; caches where each profile fits on each layer."""

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self._stacks: dict[ActorProfile, Stack] = {}
        rasters = graph.clearance_rasters
        # per-layer geometry and the raveled surfaces, shared by all profiles (surface look-ups per call)
        self._origin = np.array([r.origin_xy_m for r in rasters], np.float64).reshape(-1, 2)
        self._cell = np.array([r.cell_m for r in rasters], np.float64)
        self._shape = np.array([r.shape for r in rasters], np.int64).reshape(-1, 2)
        sizes = np.prod(self._shape, axis=1)
        self._offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self._surface = np.concatenate([r.surface_z_m.ravel() for r in rasters] or [np.zeros(0)]).astype(
            np.float64
        )

    def stack(self, profile: ActorProfile) -> Stack:
        """The stacked rasters of ``profile`` (cached)."""
        if profile not in self._stacks:
            rasters, eps = self.graph.clearance_rasters, 1e-6
            fits = [
                np.isfinite(r.surface_z_m)
                & (r.clearance_m >= profile.radius_m - eps)
                & (r.headroom_m >= profile.height_m - eps)
                for r in rasters
            ]
            sizes = np.array([r.clearance_m.size for r in rasters], np.int64)
            self._stacks[profile] = Stack(
                fit=np.concatenate([f.ravel() for f in fits] or [np.zeros(0, bool)]),
                surface_z_m=np.concatenate([r.surface_z_m.ravel() for r in rasters] or [np.zeros(0)]).astype(
                    np.float64
                ),
                clearance_m=np.concatenate([r.clearance_m.ravel() for r in rasters] or [np.zeros(0)]).astype(
                    np.float64
                ),
                offset=np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64),
                shape=np.array([r.shape for r in rasters], np.int64).reshape(-1, 2),
                origin_xy_m=np.array([r.origin_xy_m for r in rasters], np.float64).reshape(-1, 2),
                cell_m=np.array([r.cell_m for r in rasters], np.float64),
            )
        return self._stacks[profile]

    def fits(self, raster_id: int, profile: ActorProfile) -> np.ndarray:
        """(nx, ny) bool cells of a layer where ``profile`` fits (a view of the cached stack)."""
        s = self.stack(profile)
        shape = tuple(s.shape[raster_id])
        start = int(s.offset[raster_id])
        return s.fit[start : start + shape[0] * shape[1]].reshape(shape)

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
        return self.on_surface_many(raster_id, np.asarray(xy, np.float64)[None, :2], fallback_z)[0]

    def on_surface_many(
        self, raster_id: int | np.ndarray, xy: np.ndarray, fallback_z: float | np.ndarray
    ) -> np.ndarray:
        """(m, 3) points at ``xy`` (m, 2) on their layers' walking surfaces (``fallback_z`` off the
        raster); ``raster_id`` and ``fallback_z`` are scalars or (m,)."""
        rid = np.broadcast_to(np.asarray(raster_id, np.int64), (len(xy),))
        shape = self._shape[rid]
        ij = np.floor((xy - self._origin[rid]) / self._cell[rid, None]).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < shape), axis=1)
        cell_index = np.where(inside, self._offset[rid] + ij[:, 0] * shape[:, 1] + ij[:, 1], 0)
        z = np.where(inside, self._surface.take(cell_index), np.nan) if len(self._surface) else np.full(
            len(xy), np.nan
        )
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
        raster_id: int | np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> np.ndarray:
        """(m,) float64 minimum clearance along each straight line ``a[i]``-``b[i]`` ((m, 2+) float64) on
        layer ``raster_id`` (scalar or (m,)), NaN where the actor does not fit all along it.

        Samples every half cell: each must be walkable with clearance and headroom for the body, the surface
        may not jump by more than the actor's step between samples, and the body may not touch a closure.
        All lines are sampled in one go.
        """
        s = self.stack(profile)
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        result = np.full(len(a), np.nan)
        if len(a) == 0:
            return result
        rid = np.broadcast_to(np.asarray(raster_id, np.int64), (len(a),))
        cell = s.cell_m[rid]
        # lines in cell units of their layer; a straight line leaves the box of its cells only at its ends
        start = (a[:, :2] - s.origin_xy_m[rid]) / cell[:, None]
        delta = (b[:, :2] - a[:, :2]) / cell[:, None]
        shape = s.shape[rid]
        inside = np.all(
            (start >= 0) & (start < shape) & (start + delta >= 0) & (start + delta < shape), axis=1
        )
        lines = np.flatnonzero(inside)
        if len(lines) == 0:
            return result
        if len(lines) < len(a):
            rid, start, delta, shape = rid[lines], start[lines], delta[lines], shape[lines]
            a, b = a[lines], b[lines]
        n = np.maximum(2, np.ceil(2 * np.hypot(delta[:, 0], delta[:, 1])).astype(np.int64) + 1)
        first = np.zeros(len(n), np.int64)
        np.cumsum(n[:-1], out=first[1:])
        line = np.repeat(np.arange(len(n)), n)
        t = np.arange(len(line), dtype=np.float64)
        t -= first[line]
        t /= (n - 1)[line]
        u = start[line] + t[:, None] * delta[line]
        ij = np.floor(u, out=u).astype(np.int64)
        cell_index = s.offset[rid][line] + ij[:, 0] * shape[line, 1] + ij[:, 1]
        ok = np.logical_and.reduceat(s.fit.take(cell_index), first)
        if not ok.any():
            return result
        surface = s.surface_z_m.take(cell_index)
        jump = np.zeros(len(cell_index), bool)  # between a sample and the next one of the same line
        np.greater(np.abs(np.diff(surface)), profile.max_step_m + 1e-6, out=jump[:-1])
        jump[first + n - 1] = False
        ok &= ~np.logical_or.reduceat(jump, first)
        if closures:
            xy = a[line, :2] + t[:, None] * (b[line, :2] - a[line, :2])
            touched = closed_mask(
                np.column_stack([xy, surface]),
                np.zeros(len(xy)),
                closures,
                radius_m=profile.radius_m,
                height_m=profile.height_m,
            )
            ok &= ~np.logical_or.reduceat(touched, first)
        result[lines] = np.where(ok, np.minimum.reduceat(s.clearance_m.take(cell_index), first), np.nan)
        return result

"""Sight lines on a graph's clearance rasters: where an actor fits along a straight line.

Every layer's raster of one profile is kept raveled in one stacked array, so a single call tests lines on any
mix of layers: string pulling and tightening batch the lines of all the route's layers together. A call
costs far more in fixed numpy overhead than per sample (measured ~5:1 on a 200-pair benchmark), so callers
batch many lines per call rather than testing few short ones. Per sample a call takes one look-up in a
per-profile raster that holds the clearance where the body fits and no step beside the cell is too high, and
a code where it does not fit or a step is near; only lines near a step read the surface heights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.graph.types import NavGraph
from app.profiles import ActorProfile
from app.routing.closures import Closure, closed_mask

#: codes in ``Stack.fit_clearance_m``: the body does not fit, or it fits next to a step above its own
UNFIT, NEAR_STEP = -2.0, -1.0


@dataclass(frozen=True)
class Stack:
    """All layers' rasters of one profile raveled end to end; per layer its offset, shape and origin."""

    fit: np.ndarray  # (cells,) bool walkable with clearance and headroom for the profile
    surface_z_m: np.ndarray  # (cells,) float64 (NaN off the walking surface)
    clearance_m: np.ndarray  # (cells,) float64
    fit_clearance_m: np.ndarray  # (cells,) float64 clearance where the body fits off steps; UNFIT, NEAR_STEP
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
            coded = [
                np.where(f, np.where(_next_to_step(r.surface_z_m, profile.max_step_m + eps), NEAR_STEP,
                                     r.clearance_m), UNFIT).ravel()
                for f, r in zip(fits, rasters, strict=True)
            ]  # fmt: skip
            self._stacks[profile] = Stack(
                fit=np.concatenate([f.ravel() for f in fits] or [np.zeros(0, bool)]),
                surface_z_m=np.concatenate([r.surface_z_m.ravel() for r in rasters] or [np.zeros(0)]).astype(
                    np.float64
                ),
                clearance_m=np.concatenate([r.clearance_m.ravel() for r in rasters] or [np.zeros(0)]).astype(
                    np.float64
                ),
                fit_clearance_m=np.concatenate(coded or [np.zeros(0)]).astype(np.float64),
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
        rid = _per_line(raster_id, len(xy))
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
        rid = _per_line(raster_id, len(a))
        cell = s.cell_m[rid][:, None]
        # lines in cell units of their layer; a straight line leaves the box of its cells only at its ends
        start = (a[:, :2] - s.origin_xy_m[rid]) / cell
        delta = (b[:, :2] - a[:, :2]) / cell
        shape = s.shape[rid]
        end = start + delta
        inside = np.all((np.minimum(start, end) >= 0) & (np.maximum(start, end) < shape), axis=1)
        lines = np.flatnonzero(inside)
        if len(lines) < len(a):
            rid, start, delta, shape = rid[lines], start[lines], delta[lines], shape[lines]
        n = np.maximum(2, np.ceil(2 * np.hypot(delta[:, 0], delta[:, 1])).astype(np.int64) + 1)
        # per line: start, delta, first cell of its layer, its row length, samples - 1 (one repeat per call)
        line_terms = np.column_stack([start, delta, s.offset[rid], shape[:, 1], n - 1])
        if len(lines) == 0:
            return result
        cells, first = _sample_cells(line_terms, n)
        least = np.minimum.reduceat(s.fit_clearance_m.take(cells), first)
        near_step = np.flatnonzero(least == NEAR_STEP)
        if len(near_step):  # the body fits all along: is the surface jump between two samples above its step?
            mine = np.repeat(least == NEAR_STEP, n)
            sub_first = np.zeros(len(near_step), np.int64)
            np.cumsum(n[near_step][:-1], out=sub_first[1:])
            jump = np.zeros(int(mine.sum()), bool)
            step_m = np.abs(np.diff(s.surface_z_m.take(cells[mine])))
            np.greater(step_m, profile.max_step_m + 1e-6, out=jump[:-1])
            jump[sub_first + n[near_step] - 1] = False
            least[near_step] = np.where(
                np.logical_or.reduceat(jump, sub_first), UNFIT,
                np.minimum.reduceat(s.clearance_m.take(cells[mine]), sub_first),
            )  # fmt: skip
        if closures:
            line = np.repeat(np.arange(len(n)), n)
            t = (np.arange(len(line)) - first[line]) / (n - 1)[line]
            xy = a[lines[line], :2] + t[:, None] * (b[lines[line], :2] - a[lines[line], :2])
            touched = closed_mask(
                np.column_stack([xy, s.surface_z_m.take(cells)]),
                np.zeros(len(xy)),
                closures,
                radius_m=profile.radius_m,
                height_m=profile.height_m,
            )
            least[np.logical_or.reduceat(touched, first)] = UNFIT
        result[lines] = np.where(least >= 0, least, np.nan)
        return result


def _per_line(raster_id: int | np.ndarray, m: int) -> np.ndarray:
    """(m,) int64 layer of each line from a scalar or (m,) ``raster_id`` (``np.full``: cheaper than
    ``np.broadcast_to`` on small batches)."""
    rid = np.asarray(raster_id, np.int64)
    return np.full(m, rid) if rid.ndim == 0 else rid


def _next_to_step(surface_z_m: np.ndarray, max_step_m: float) -> np.ndarray:
    """(nx, ny) bool cells whose surface differs by more than ``max_step_m`` from one of its eight
    neighbours' (both finite). Two successive samples of a line lie in one cell or in neighbours, so a line
    crossing no such cell has no step above ``max_step_m``.

    >>> _next_to_step(np.array([[0.0, 0.0, 0.3], [0.0, np.nan, 0.0]]), 0.2).astype(int)
    array([[0, 1, 1],
           [0, 0, 1]])
    """
    z = np.asarray(surface_z_m, np.float64)
    near = np.zeros(z.shape, bool)
    nx, ny = z.shape
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        here = (slice(0, nx - dx), slice(max(0, -dy), ny - max(0, dy)))
        there = (slice(dx, nx), slice(max(0, dy), ny - max(0, -dy)))
        big = np.abs(z[here] - z[there]) > max_step_m
        near[here] |= big
        near[there] |= big
    return near


def _sample_cells(line_terms: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sum(count),) int64 stacked cell index of every sample of each line, and (m,) int64 the first sample
    of each line.

    ``line_terms`` (m, 7) float64 holds per line its start and delta in cells, its layer's first cell and row
    length, and its sample count - 1 (``count`` (m,) int64); sample ``k`` sits at
    ``start + k / (count - 1) * delta``.
    """
    first = np.zeros(len(count), np.int64)
    np.cumsum(count[:-1], out=first[1:])
    terms = np.repeat(line_terms, count, axis=0)
    k = np.arange(len(terms), dtype=np.float64)
    k -= np.repeat(first, count)
    k /= terms[:, 6]
    x = np.floor(terms[:, 0] + k * terms[:, 2])
    y = np.floor(terms[:, 1] + k * terms[:, 3])
    x *= terms[:, 5]
    x += y
    x += terms[:, 4]
    return x.astype(np.int64), first

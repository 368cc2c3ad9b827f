"""Sight lines on a graph's clearance rasters: where an actor fits along a straight line.

Every layer's raster of one profile is kept raveled in one stacked array (:class:`Stack`), which the compiled
kernels of :mod:`app.routing.kernels` walk. Per sample a line takes one look-up in a per-profile raster that
holds the clearance where the body fits and no step beside the cell is too high, and a code where it does not
fit or a step is near; only samples near a step read the surface heights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.frame import cell_centres, cell_span, cells_containing
from app.graph.types import NavGraph
from app.profiles import ActorProfile
from app.routing.closures import Closure, closure_arrays
from app.routing.kernels import NEAR_STEP, UNFIT, first_in_sight, lines_clearance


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

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """Rasters for the kernels: fit codes, clearance, surface, offset, shape, origin, cell."""
        return (
            self.fit_clearance_m,
            self.clearance_m,
            self.surface_z_m,
            self.offset,
            self.shape,
            self.origin_xy_m,
            self.cell_m,
        )


def body_of(profile: ActorProfile) -> tuple[float, float, float]:
    """The actor's (max step, radius, height) [m] as the kernels take them."""
    return float(profile.max_step_m), float(profile.radius_m), float(profile.height_m)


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
        i, j = cells_containing(np.asarray(xy)[:2], raster.origin_xy_m, raster.cell_m)
        inside = 0 <= i < raster.shape[0] and 0 <= j < raster.shape[1]
        return bool(inside and self.fits(raster_id, profile)[i, j])

    def nearest_fits(
        self, raster_id: int, xy: np.ndarray, profile: ActorProfile, within_m: float
    ) -> np.ndarray:
        """(m, 2) centres of the layer's cells where ``profile`` fits within ``within_m`` of ``xy`` (2,),
        nearest first (a point the body does not fit at moves no farther than it must)."""
        raster = self.graph.clearance_rasters[raster_id]
        lo, hi = cell_span(np.asarray(xy)[:2] - within_m, np.asarray(xy)[:2] + within_m, raster.origin_xy_m,
                           raster.cell_m)
        lo, hi = np.maximum(lo, 0), np.minimum(hi, raster.shape)
        ix, iy = np.nonzero(self.fits(raster_id, profile)[lo[0] : hi[0], lo[1] : hi[1]])
        centres = cell_centres(np.column_stack([ix + lo[0], iy + lo[1]]), raster.origin_xy_m, raster.cell_m)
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
        ij = cells_containing(xy, self._origin[rid], self._cell[rid, None])
        inside = np.all((ij >= 0) & (ij < shape), axis=1)
        cell_index = np.where(inside, self._offset[rid] + ij[:, 0] * shape[:, 1] + ij[:, 1], 0)
        z = np.where(inside, self._surface.take(cell_index), np.nan) if len(self._surface) else np.full(
            len(xy), np.nan
        )
        return np.column_stack([xy, np.where(np.isfinite(z), z, fallback_z)])

    def first_in_sight(
        self,
        raster_id: int,
        candidates_xy: np.ndarray,
        centre: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> np.ndarray | None:
        """(3,) the first of ``candidates_xy`` (m, 2+), put on the layer's surface, from which ``profile``
        fits in a straight line to ``centre`` (3,); None if none does (a candidate on the centre neither)."""
        if not 0 <= raster_id < len(self._cell):  # the kernels do not check indices
            raise ValueError(f"no layer {raster_id}: the graph has {len(self._cell)}")
        found, z = first_in_sight(
            self.stack(profile).arrays,
            int(raster_id),
            np.ascontiguousarray(np.asarray(candidates_xy, np.float64)[:, :2]),
            np.asarray(centre, np.float64),
            body_of(profile),
            closure_arrays(closures),
        )
        return None if found < 0 else np.array([candidates_xy[found][0], candidates_xy[found][1], z])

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
        may not jump by more than the actor's step between samples, and the body may not touch a closure
        (:func:`app.routing.kernels.line_clearance`).
        """
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        layers = _per_line(raster_id, len(a))
        if len(layers) and not 0 <= layers.min() <= layers.max() < len(self._cell):
            raise ValueError(f"no layer {layers.min()}..{layers.max()}: the graph has {len(self._cell)}")
        return lines_clearance(
            self.stack(profile).arrays,
            layers,
            a,
            b,
            *body_of(profile),
            closure_arrays(closures),
        )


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

"""Closed space a route must avoid (a fire zone, a cordon): axis-aligned boxes and polygon prisms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.routing.kernels import ClosureArrays, bodies_touch


@dataclass(frozen=True)
class BoxClosure:
    """Closed axis-aligned box (local frame): ``lo`` and ``hi`` (3,) float64 corners in metres."""

    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class PolygonClosure:
    """Closed prism (local frame): polygon ``xy`` (k, 2) float64 [m] from ``z_min_m`` to ``z_max_m``."""

    xy: np.ndarray
    z_min_m: float
    z_max_m: float


Closure = BoxClosure | PolygonClosure


@dataclass(frozen=True)
class ClosureBudget:
    """What one route query may close, so that its cost stays bounded whatever a client sends."""

    max_closures: int = 64
    """[Units: closures] [Limit: >= 1] Boxes plus polygons of one query."""
    max_polygon_vertices: int = 256
    """[Units: vertices] [Limit: >= 3] Vertices of one polygon."""
    max_total_vertices: int = 2048
    """[Units: vertices] [Limit: >= 3] Vertices of all polygons of one query."""
    reach_m: float = 1000.0
    """[Units: m] [Limit: > 0] Polygon vertices farther than this from the building's box are refused;
    boxes are clipped to the building's box grown by this."""
    max_edge_tests: int = 20_000_000
    """[Units: tests] [Limit: >= 1] Polygon edge tests of the graph's nodes (vertex count times the nodes
    inside the polygon's box, summed; about 20 ms of compiled code per 10 M)."""


#: the budget of every route query (the API's and the command line's)
CLOSURE_BUDGET = ClosureBudget()


def closed_mask(
    xyz: np.ndarray,
    half_size_m: np.ndarray,
    closures: tuple[Closure, ...],
    *,
    radius_m: float,
    height_m: float,
) -> np.ndarray:
    """Which bodies standing on squares of ``xyz`` would touch a closure.

    A body is the square footprint of half side ``half_size_m`` grown by ``radius_m`` from the walking
    surface ``z`` up to ``z + height_m``.

    Parameters
    ----------
    xyz : (n, 3) float64 footprint centres on the walking surface
    half_size_m : (n,) float64 half footprint side (0 for points), or a scalar

    Returns
    -------
    (n,) bool

    >>> box = BoxClosure(np.array([0.0, 0, 0]), np.array([1.0, 1, 1]))
    >>> closed_mask(np.array([[1.2, 0.5, 0.0], [1.5, 0.5, 0.0]]), np.zeros(2), (box,),
    ...             radius_m=0.25, height_m=1.8).tolist()
    [True, False]
    """
    return bodies_touch(
        np.ascontiguousarray(xyz, np.float64),
        np.ascontiguousarray(np.broadcast_to(half_size_m, len(xyz)), np.float64),
        float(radius_m),
        float(height_m),
        closure_arrays(closures),
    )


def closure_arrays(closures: tuple[Closure, ...]) -> ClosureArrays:
    """``closures`` as the arrays the compiled kernels take (empty arrays for none)."""
    if not closures:
        return NO_CLOSURES
    boxes = [np.concatenate([c.lo, c.hi]) for c in closures if isinstance(c, BoxClosure)]
    polygons = [c for c in closures if isinstance(c, PolygonClosure)]
    sizes = [len(p.xy) for p in polygons]
    bounds = [np.concatenate([np.min(p.xy, axis=0), np.max(p.xy, axis=0)]) for p in polygons]
    return ClosureArrays(
        boxes=np.array(boxes, np.float64).reshape(-1, 6),
        polygon_xy=np.concatenate([np.asarray(p.xy, np.float64) for p in polygons] or [np.zeros((0, 2))]),
        polygon_start=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        polygon_z=np.array([(p.z_min_m, p.z_max_m) for p in polygons], np.float64).reshape(-1, 2),
        polygon_box=np.array(bounds, np.float64).reshape(-1, 4),
    )


def closure_bounds(closure: Closure) -> np.ndarray:
    """(4,) float64 x_min, y_min, x_max, y_max of a closure's footprint."""
    if isinstance(closure, BoxClosure):
        return np.array([closure.lo[0], closure.lo[1], closure.hi[0], closure.hi[1]], np.float64)
    return np.concatenate([np.min(closure.xy, axis=0), np.max(closure.xy, axis=0)])


def closure_work(xyz: np.ndarray, closures: tuple[Closure, ...], *, grow_m: float, height_m: float) -> int:
    """Edge tests the closure checks of bodies standing at ``xyz`` (n, 3) cost: for each polygon, its vertex
    count times the bodies within ``grow_m`` of its box and ``height_m`` of its z range (the others are
    skipped by the pre-filters of :func:`app.routing.kernels.body_touches`)."""
    work = 0
    for closure in closures:
        if isinstance(closure, PolygonClosure):
            x0, y0, x1, y1 = closure_bounds(closure)
            near = (xyz[:, 0] >= x0 - grow_m) & (xyz[:, 0] <= x1 + grow_m)
            near &= (xyz[:, 1] >= y0 - grow_m) & (xyz[:, 1] <= y1 + grow_m)
            near &= (xyz[:, 2] <= closure.z_max_m) & (xyz[:, 2] + height_m >= closure.z_min_m)
            work += len(closure.xy) * int(np.count_nonzero(near))
    return work


#: no closures (the common case: built once)
NO_CLOSURES = ClosureArrays(
    np.zeros((0, 6)), np.zeros((0, 2)), np.zeros(1, np.int64), np.zeros((0, 2)), np.zeros((0, 4))
)

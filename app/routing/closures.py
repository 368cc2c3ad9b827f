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
    return ClosureArrays(
        boxes=np.array(boxes, np.float64).reshape(-1, 6),
        polygon_xy=np.concatenate([np.asarray(p.xy, np.float64) for p in polygons] or [np.zeros((0, 2))]),
        polygon_start=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        polygon_z=np.array([(p.z_min_m, p.z_max_m) for p in polygons], np.float64).reshape(-1, 2),
    )


#: no closures (the common case: built once)
NO_CLOSURES = ClosureArrays(np.zeros((0, 6)), np.zeros((0, 2)), np.zeros(1, np.int64), np.zeros((0, 2)))

"""Closed space a route must avoid (a fire zone, a cordon): axis-aligned boxes and polygon prisms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    half_size_m : (n,) float64 half footprint side (0 for points)

    Returns
    -------
    (n,) bool

    >>> box = BoxClosure(np.array([0.0, 0, 0]), np.array([1.0, 1, 1]))
    >>> closed_mask(np.array([[1.2, 0.5, 0.0], [1.5, 0.5, 0.0]]), np.zeros(2), (box,),
    ...             radius_m=0.25, height_m=1.8).tolist()
    [True, False]
    """
    grow = half_size_m + radius_m
    closed = np.zeros(len(xyz), bool)
    for closure in closures:
        if isinstance(closure, BoxClosure):
            lo, hi = closure.lo, closure.hi
            inside = np.all(
                (xyz[:, :2] + grow[:, None] >= lo[:2]) & (xyz[:, :2] - grow[:, None] <= hi[:2]), 1
            )
            inside &= (xyz[:, 2] <= hi[2]) & (xyz[:, 2] + height_m >= lo[2])
        else:
            inside = _near_polygon(xyz[:, :2], closure.xy, grow)
            inside &= (xyz[:, 2] <= closure.z_max_m) & (xyz[:, 2] + height_m >= closure.z_min_m)
        closed |= inside
    return closed


def _near_polygon(xy: np.ndarray, polygon: np.ndarray, reach_m: np.ndarray) -> np.ndarray:
    """Points inside ``polygon`` or within ``reach_m`` of its boundary (even-odd rule, vectorised)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    px, py = xy[:, None, 0], xy[:, None, 1]
    crosses = ((a[:, 1] > py) != (b[:, 1] > py)) & (
        px
        < (b[:, 0] - a[:, 0]) * (py - a[:, 1]) / np.where(b[:, 1] == a[:, 1], 1.0, b[:, 1] - a[:, 1])
        + a[:, 0]
    )
    inside = np.count_nonzero(crosses, axis=1) % 2 == 1
    ab = b - a
    t = np.clip(((xy[:, None, :] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    distance = np.linalg.norm(xy[:, None, :] - (a + t[..., None] * ab), axis=-1).min(axis=1)
    return inside | (distance <= reach_m)

"""Line-of-sight string pulling on the clearance rasters: straight legs where the body fits.

Graph paths run through node centres; pulling them taut on the leaf-resolution rasters (every half cell
walkable, with clearance and headroom for the body, no step above the actor's, no closure touched) makes
them as short as the space allows. The searches run in compiled code (:mod:`app.routing.kernels`), one
sight line after another.
"""

from __future__ import annotations

import numpy as np

from app.profiles import ActorProfile
from app.routing import kernels
from app.routing.closures import Closure, closure_arrays
from app.routing.sight import Sight, body_of

__all__ = ["Sight", "drop_collinear", "pull_string", "tighten"]

#: fractions of the move towards the chord tried per round; two rounds give sixteenths (1/16 of the move)
TIGHTEN_SPLIT = 4


def drop_collinear(xyz: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """Indices of the vertices of ``xyz`` (k, 3) to keep: a vertex on the straight line between its
    neighbours on one layer goes, since the line of sight past it is the same two legs. Graph paths on a leaf
    grid are mostly such runs, so string pulling then tests far fewer sight lines
    (:func:`app.routing.kernels.drop_collinear`)."""
    return kernels.drop_collinear(np.ascontiguousarray(xyz, np.float64), np.asarray(layer, np.int64))


def pull_string(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    leg_clearance: np.ndarray,
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> tuple[np.ndarray, list[float]]:
    """Greedy line-of-sight shortcuts within each run of vertices on one layer
    (:func:`app.routing.kernels.pull_string`).

    ``leg_clearance`` (k - 1,) bounds each leg between consecutive vertices (kept when no shortcut is seen).
    Returns the indices of the vertices kept and the minimum clearance of every kept segment.
    """
    keep, clearance = kernels.pull_string(
        sight.stack(profile).arrays,
        np.asarray(layer, np.int64),
        np.ascontiguousarray(xyz, np.float64),
        np.asarray(leg_clearance, np.float64),
        body_of(profile),
        closure_arrays(closures),
    )
    return keep, clearance.tolist()


def tighten(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    clearance: list[float],
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> list[float]:
    """Slide inner vertices of ``xyz`` (k, 3) float64 (in place) towards the chord of their neighbours while
    both sight lines hold (:func:`app.routing.kernels.tighten`); returns the segments' least clearance.

    Pulled vertices sit on node centres, which near a corner may lie a cell or a large node away from
    the taut line; moving them puts them where the body just clears the corner.
    """
    segment = np.array(clearance, np.float64)
    kernels.tighten(
        sight.stack(profile).arrays,
        np.asarray(layer, np.int64),
        xyz,
        segment,
        body_of(profile),
        closure_arrays(closures),
        TIGHTEN_SPLIT,
    )
    return segment.tolist()

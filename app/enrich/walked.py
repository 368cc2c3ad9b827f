"""The space the scanner's carrier walked through: free, whatever the scan shows there at other moments.

A hand-held (or helmet, or backpack) scan is made by someone walking; the trajectory is the scanner head's
path. Where it passed, a body of ``radius_m`` stood from the floor walked on up to the head, so whatever the
scan shows inside that swept body was there only while the walker was elsewhere: people walking the same
route ahead of or behind the scanner (ghost points smeared along corridors and through doors), a door leaf
swung into the way. Occupancy evidence from one moment is outweighed by a body that stood there at
another: the full leaves inside the swept body are *transient*. No stage claims them, the graph sees free
space there and their points stay unclassified.

The floor walked on is the storey floor the head is ``trajectory_height_min_m`` .. ``trajectory_height_max_m``
above (:class:`app.config.StoreyConfig`); the body starts ``foot_clearance_m`` above it so that the floor,
a threshold and a stair nosing are never swept, and ends ``head_margin_m`` above the head, on a floor no
lower than ``carrier_height_m`` (the carrier's own head above a hand-held scanner); a lintel or a soffit
lies above the walker. Where no storey floor lies that far below the head (on a stair, over a floor no
storey holds) only the body from ``trajectory_height_min_m`` below the head up is swept.

A leaf whose surface faces up (a tread, a landing, a threshold, a floor a riser above the storey's) is
never swept: the walker may have stood on it, as on the first treads of a stair where the head is still
within carrying height of the storey floor below. A ghost is a body seen from the side, so this keeps
little of it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from app.config import WalkedConfig
from app.frame import cells_containing, cells_covering
from app.octree.types import FullLeaves, OctreeFrame
from app.protocols import StoreyLike

#: nearest walked samples looked at per leaf: a line passes a leaf within ``radius_m`` a handful of times
#: at the sample spacing used (a quarter of the radius), so loops and storeys above one another fit
NEIGHBOURS = 48


def walked_samples(trajectory_local: np.ndarray, *, spacing_m: float, max_gap_m: float) -> np.ndarray:
    """The walked line as points at most ``spacing_m`` apart, none across a jump longer than ``max_gap_m``.

    Parameters
    ----------
    trajectory_local : (m, 3) float
        Scanner head positions in walking order, local frame [m].
    spacing_m, max_gap_m : float
        [m].

    Returns
    -------
    (k, 3) float64
        The recorded positions, then the points between them (unordered along the walk).

    Examples
    --------
    >>> line = np.array([[0.0, 0, 1.5], [1.0, 0, 1.5], [9.0, 0, 1.5]])
    >>> np.unique(walked_samples(line, spacing_m=0.25, max_gap_m=2.0)[:, 0]).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0, 9.0]
    """
    path = np.asarray(trajectory_local, dtype=np.float64).reshape(-1, 3)
    if len(path) < 2:
        return path.copy()
    step = np.diff(path, axis=0)
    length = np.linalg.norm(step, axis=1)
    pieces = np.where(length <= max_gap_m, cells_covering(length, spacing_m), 0)
    pieces = np.maximum(pieces, 0)
    segment = np.repeat(np.arange(len(step)), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    t = (np.arange(int(pieces.sum())) - first) / np.maximum(pieces[segment], 1)
    inner = path[segment] + step[segment] * t[:, None]
    return np.concatenate([path, inner])  # every recorded position, and the points between close ones


def body_band(head_z_m: np.ndarray, floors_z_m: np.ndarray, *, min_height_m: float, max_height_m: float,
              cfg: WalkedConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest z of the walker's body under each head position [m].

    Examples
    --------
    >>> lo, hi = body_band(np.array([1.6, 4.6, 2.9]), np.array([0.0, 3.0]), min_height_m=1.2,
    ...                    max_height_m=1.8, cfg=WalkedConfig())
    >>> lo.round(2).tolist(), hi.round(2).tolist()   # on floor 0, on floor 1, on a stair between
    ([0.1, 3.1, 1.8], [1.95, 4.95, 3.0])
    """
    head = np.asarray(head_z_m, dtype=np.float64)
    floors = np.sort(np.asarray(floors_z_m, dtype=np.float64))
    lo = head - min_height_m  # no floor found below: sweep from the lowest carrying height only
    top = head + cfg.head_margin_m
    if floors.size:
        # the highest floor at least min_height_m below the head
        below = np.searchsorted(floors, head - min_height_m, side="right") - 1
        floor = floors[np.clip(below, 0, None)]
        on_floor = (below >= 0) & (head - floor <= max_height_m)
        lo = np.where(on_floor, floor, lo)
        top = np.where(on_floor, np.maximum(top, floor + cfg.carrier_height_m), top)
    return lo + cfg.foot_clearance_m, top


def swept_leaves(full: FullLeaves, trajectory_local: np.ndarray | None, storeys: Sequence[StoreyLike], *,
                 frame: OctreeFrame, min_height_m: float, max_height_m: float, cfg: WalkedConfig,
                 standable: np.ndarray | None = None) -> np.ndarray:
    """Full leaves inside the body swept along the trajectory (see the module docstring).

    Parameters
    ----------
    full : FullLeaves
    trajectory_local : (m, 3) float or None
        Scanner head positions in walking order, local frame [m]; None: nothing is swept.
    storeys : sequence of StoreyLike
        Storeys (only their ``floor_z_m`` is read, local frame).
    frame : OctreeFrame
    min_height_m, max_height_m : float
        Carrying height of the scanner above the floor walked on (``StoreyConfig.trajectory_height_*``) [m].
    cfg : WalkedConfig
    standable : (n_full,) bool, optional
        Leaves whose surface faces up (horizontal): never swept.

    Returns
    -------
    (n_full,) bool
    """
    swept = np.zeros(len(full), dtype=bool)
    if trajectory_local is None or not cfg.enabled or cfg.radius_m <= 0 or len(full) == 0:
        return swept
    samples = walked_samples(trajectory_local, spacing_m=cfg.radius_m / 4, max_gap_m=cfg.max_sample_gap_m)
    if len(samples) == 0:
        return swept
    lo, hi = body_band(samples[:, 2], np.array([s.floor_z_m for s in storeys], dtype=np.float64),
                       min_height_m=min_height_m, max_height_m=max_height_m, cfg=cfg)
    centroid = frame.origin + full.sum_xyz / full.counts[:, None]
    reach = cfg.radius_m + frame.length_m(0.5)
    # only leaves whose column lies near the line are looked up
    near = _near_columns(full.ijk[:, :2], samples[:, :2], frame, reach)
    near &= (centroid[:, 2] >= lo.min()) & (centroid[:, 2] <= hi.max())
    if standable is not None:
        near &= ~standable
    candidates = np.flatnonzero(near)
    if candidates.size == 0:
        return swept
    tree = cKDTree(samples[:, :2])
    k = min(NEIGHBOURS, len(samples))
    _, index = tree.query(centroid[candidates, :2], k=k, distance_upper_bound=reach)
    index = index.reshape(len(candidates), k)
    found = index < len(samples)
    safe = np.where(found, index, 0)
    z = centroid[candidates, 2][:, None]
    inside = found & (z >= lo[safe]) & (z <= hi[safe])
    swept[candidates[inside.any(axis=1)]] = True
    return swept


def _near_columns(leaf_ij: np.ndarray, samples_xy: np.ndarray, frame: OctreeFrame,
                  reach_m: float) -> np.ndarray:
    """Leaves whose (i, j) column lies within ``reach_m`` (plus a cell) of a walked sample, by a raster."""
    cells = cells_containing(samples_xy, frame.origin[:2], frame.leaf_size_m)
    lo = np.minimum(cells.min(axis=0), leaf_ij.min(axis=0)) - 1
    shape = tuple(int(v) for v in np.maximum(cells.max(axis=0), leaf_ij.max(axis=0)) - lo + 2)
    raster = np.zeros(shape, dtype=bool)
    raster[cells[:, 0] - lo[0], cells[:, 1] - lo[1]] = True
    radius = frame.cells_covering(reach_m) + 1
    disk = np.hypot(*np.mgrid[-radius:radius + 1, -radius:radius + 1]) <= radius
    raster = ndimage.binary_dilation(raster, structure=disk)
    ij = leaf_ij.astype(np.int64) - lo
    return raster[ij[:, 0], ij[:, 1]]

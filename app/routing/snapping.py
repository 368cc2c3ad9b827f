"""The walking surface under a query point: which graph node's footprint a point stands on.

Nodes are bucketed once per router on a square grid of the plan (``BUCKET_M``), so a query scans the few
buckets its reach overlaps in compiled code instead of gathering hundreds of kd-tree candidates into numpy
arrays (a large cover square reaches 0.8 m from its centre, so every query has that many neighbours).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.frame import cells_containing
from app.routing.jit import compiled

#: edge of the plan grid that buckets node centres [m]
BUCKET_M = 0.5
#: nodes whose surfaces lie this close under the highest one count as the same surface [m]
SAME_SURFACE_M = 0.05


@dataclass(frozen=True)
class NodeGrid:
    """Node centres bucketed on a plan grid: ``order[start[b]:start[b + 1]]`` are bucket b's nodes."""

    origin_xy_m: np.ndarray  # (2,) float64 corner of bucket (0, 0)
    shape: tuple[int, int]
    start: np.ndarray  # (buckets + 1,) int64
    order: np.ndarray  # (n,) int64 node ids by bucket
    xyz: np.ndarray  # (n, 3) float64 node centres on their surfaces
    half_m: np.ndarray  # (n,) float64 half footprint side
    max_half_m: float

    @classmethod
    def of(cls, node_xyz: np.ndarray, node_size_m: np.ndarray) -> NodeGrid:
        """The grid of nodes at ``node_xyz`` (n, 3) with square footprints of side ``node_size_m`` (n,)."""
        xyz = np.ascontiguousarray(node_xyz, np.float64)
        origin = xyz[:, :2].min(axis=0) if len(xyz) else np.zeros(2)
        ij = cells_containing(xyz[:, :2], origin, BUCKET_M)
        shape = (int(ij[:, 0].max(initial=0)) + 1, int(ij[:, 1].max(initial=0)) + 1)
        bucket = ij[:, 0] * shape[1] + ij[:, 1]
        order = np.argsort(bucket, kind="stable")
        start = np.searchsorted(bucket[order], np.arange(shape[0] * shape[1] + 1))
        half = np.asarray(node_size_m, np.float64) / 2
        return cls(origin, shape, start, order, xyz, half, float(half.max(initial=0.0)))

    def node_under(self, point: np.ndarray, tolerance_m: float, below_m: float, above_m: float) -> int:
        """The node whose footprint ``point`` (3,) stands on, or -1.

        Candidates are nodes whose square footprint is within ``tolerance_m`` of the point in plan and whose
        surface lies at most ``above_m`` under it and at most ``below_m`` over it; of these the point stands
        on the highest surface (within ``SAME_SURFACE_M``), on the footprint closest in plan (the lowest
        node id among equals).
        """
        return int(
            _node_under(
                self.origin_xy_m,
                self.shape[0],
                self.shape[1],
                self.start,
                self.order,
                self.xyz,
                self.half_m,
                self.max_half_m + tolerance_m,
                float(point[0]),
                float(point[1]),
                float(point[2]),
                float(tolerance_m),
                float(below_m),
                float(above_m),
            )
        )


@compiled
def _node_under(origin, nx, ny, start, order, xyz, half, reach, x, y, z, tolerance, below_max, above_max):  # type: ignore[no-untyped-def]  # noqa: E501
    # the buckets the reach overlaps, by the rule NodeGrid.of buckets nodes with (app.frame.cells_containing,
    # inline: compiled code cannot call it); tests/test_routing_kernels.py checks that they agree
    i0 = max(0, math.floor((x - reach - origin[0]) / BUCKET_M))
    i1 = min(nx - 1, math.floor((x + reach - origin[0]) / BUCKET_M))
    j0 = max(0, math.floor((y - reach - origin[1]) / BUCKET_M))
    j1 = min(ny - 1, math.floor((y + reach - origin[1]) / BUCKET_M))
    lowest_below = math.inf
    for pass_ in range(2):  # the highest surface under the point, then the closest footprint on it
        best, best_offset = -1, math.inf
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                b = i * ny + j
                for k in range(start[b], start[b + 1]):
                    v = order[k]
                    offset = max(abs(xyz[v, 0] - x), abs(xyz[v, 1] - y)) - half[v]
                    below = z - xyz[v, 2]
                    if offset > tolerance or below < -below_max or below > above_max:
                        continue
                    if pass_ == 0:
                        lowest_below = min(lowest_below, below)
                    elif below <= lowest_below + SAME_SURFACE_M and (
                        offset < best_offset or (offset == best_offset and v < best)
                    ):
                        best, best_offset = v, offset
        if lowest_below == math.inf:
            return -1
    return best

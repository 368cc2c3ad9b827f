"""Exact shortest paths in compiled code: A* with the ALT heuristic.

``networkx.astar_path`` runs in Python: about 860 ms per query on a 143 k-node three-storey graph. The A*
here is the same algorithm compiled with numba (binary heap, lazy deletion): it touches only the nodes it
settles, where ``scipy.sparse.csgraph.dijkstra`` (used for the landmark and portal tables, which need whole
trees) allocates, validates and returns arrays over the whole graph on every call. ``h`` is the larger of
the straight-line distance and the landmark bound ``|d(L, goal) - d(L, v)|`` (ALT: Goldberg & Harrenstein
2005) over a few landmarks per profile (the stair ends and far corners), which steers searches between
storeys to the stairs instead of flooding every floor. Closures only remove nodes, so the landmark
distances of the open graph remain lower bounds.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from app.routing.jit import compiled

#: distances standing in for "unreachable from this landmark" (keeps the landmark bounds finite)
FAR_M = 1e6
#: landmarks a query's heuristic uses per goal (the tightest at its start)
LANDMARKS_PER_QUERY = 3
#: relative shrink of the straight-line bound (edge lengths are float32-rounded straight lines)
STRAIGHT_SLACK = 1e-6


def landmark_distances(csr: csr_matrix, seeds: np.ndarray, count: int) -> np.ndarray:
    """(count, n) float64 distances from landmarks: ``seeds`` first, then farthest-point picks.

    Unreachable entries are ``FAR_M``.
    """
    chosen = [int(s) for s in seeds[:count]]
    distance = dijkstra(csr, indices=chosen) if chosen else np.empty((0, csr.shape[0]))
    while len(chosen) < min(count, csr.shape[0]):
        nearest = np.where(np.isfinite(distance), distance, -1.0).min(axis=0) if len(distance) else None
        pick = int(np.argmax(nearest)) if nearest is not None else 0
        chosen.append(pick)
        distance = np.vstack([distance, dijkstra(csr, indices=pick)])
    return np.where(np.isfinite(distance), distance, FAR_M)


@dataclass(frozen=True)
class SearchGraph:
    """One profile's graph as the compiled A* reads it: CSR arrays, node positions and layers, landmarks."""

    indptr: np.ndarray  # (n + 1,) int64
    indices: np.ndarray  # (nnz,) int64 target node of each directed edge
    weights: np.ndarray  # (nnz,) float64 edge length [m]
    xyz: np.ndarray  # (n, 3) float64 node positions [m]
    node_layer: np.ndarray  # (n,) int64
    landmarks: np.ndarray  # (k, n) float64 from :func:`landmark_distances`

    @classmethod
    def from_csr(
        cls, csr: csr_matrix, xyz: np.ndarray, node_layer: np.ndarray, landmarks: np.ndarray
    ) -> SearchGraph:
        """The search graph of the symmetric edge-length CSR ``csr`` (n, n)."""
        return cls(
            indptr=csr.indptr.astype(np.int64),
            indices=csr.indices.astype(np.int64),
            weights=csr.data.astype(np.float64),
            xyz=np.ascontiguousarray(xyz, np.float64),
            node_layer=np.asarray(node_layer, np.int64),
            landmarks=np.ascontiguousarray(landmarks, np.float64),
        )

    def path(
        self,
        start: int,
        goals: np.ndarray,
        *,
        blocked: np.ndarray | None = None,
        layer: int = -1,
        limit_m: float = math.inf,
    ) -> tuple[np.ndarray, float] | None:
        """A shortest path from ``start`` to the nearest of ``goals`` (g,) int64 and its length [m], or None
        when no goal is reachable within ``limit_m``.

        ``blocked`` (n,) bool removes nodes (closed space); ``layer >= 0`` keeps the search on that layer.
        Returns the (k,) int64 nodes from ``start`` to the goal reached.
        """
        found, length = _astar(
            self.indptr,
            self.indices,
            self.weights,
            self.xyz,
            self.node_layer,
            self.landmarks,
            int(start),
            np.asarray(goals, np.int64),
            np.zeros(0, np.bool_) if blocked is None else np.asarray(blocked, np.bool_),
            int(layer),
            float(limit_m),
            LANDMARKS_PER_QUERY,
        )
        return None if len(found) == 0 else (found, float(length))


@compiled
def walk_back(predecessor, node):  # type: ignore[no-untyped-def]
    """(k,) int64 nodes from ``node`` back to its tree's root along ``predecessor`` (n,) (-1: the root)."""
    count, at = 1, node
    while predecessor[at] >= 0:
        at = predecessor[at]
        count += 1
    chain = np.empty(count, np.int64)
    chain[0] = node
    for k in range(1, count):
        chain[k] = predecessor[chain[k - 1]]
    return chain


@compiled
def _astar(indptr, indices, weights, xyz, node_layer, landmarks, start, goals, blocked, layer, limit_m, per_goal):  # type: ignore[no-untyped-def]  # noqa: E501
    """A* from ``start`` to the nearest of ``goals``; (path (k,) int64, length) or (empty, inf).

    The heuristic is, for the nearest goal, the larger of the straight-line distance and the landmark bound
    ``|d(L, goal) - d(L, v)|`` over the ``per_goal`` landmarks with the tightest bound at the start (any
    subset is a consistent bound). Removing nodes or edges only lengthens paths, so it stays a lower bound
    on a layer or with blocked nodes.
    """
    n, landmark_count, goal_count = indptr.shape[0] - 1, landmarks.shape[0], goals.shape[0]
    use = np.full((goal_count, per_goal), -1, np.int64)
    for q in range(goal_count):
        gain = np.full(landmark_count, -math.inf)
        for m in range(landmark_count):
            to_goal, at_start = landmarks[m, goals[q]], landmarks[m, start]
            if to_goal < FAR_M:
                gain[m] = abs(at_start - to_goal) if at_start < FAR_M else -1.0
        order = np.argsort(-gain)
        for k in range(min(per_goal, landmark_count)):
            if gain[order[k]] > -math.inf:
                use[q, k] = order[k]
    is_goal = np.zeros(n, np.bool_)
    is_goal[goals] = True
    check_blocked = blocked.shape[0] > 0
    distance = np.full(n, math.inf)
    predecessor = np.full(n, -1, np.int64)
    settled = np.zeros(n, np.bool_)
    distance[start] = 0.0
    heap = [(0.0, start)]
    while len(heap):
        f, u = heapq.heappop(heap)
        if settled[u]:
            continue
        if f > limit_m:
            break
        settled[u] = True
        if is_goal[u]:
            return walk_back(predecessor, u)[::-1].copy(), distance[u]
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if settled[v] or (check_blocked and blocked[v]) or (layer >= 0 and node_layer[v] != layer):
                continue
            through = distance[u] + weights[e]
            if through < distance[v]:
                distance[v], predecessor[v] = through, u
                bound = math.inf
                for q in range(goal_count):
                    g = goals[q]
                    dx, dy, dz = xyz[v, 0] - xyz[g, 0], xyz[v, 1] - xyz[g, 1], xyz[v, 2] - xyz[g, 2]
                    # edge lengths are float32-rounded distances: shrink the straight line to stay below
                    here = math.sqrt(dx * dx + dy * dy + dz * dz) * (1.0 - STRAIGHT_SLACK)
                    for k in range(per_goal):
                        m = use[q, k]
                        if m >= 0:
                            here = max(here, abs(landmarks[m, g] - landmarks[m, v]))
                    bound = min(bound, here)
                heapq.heappush(heap, (through + bound, v))
    return np.zeros(0, np.int64), math.inf

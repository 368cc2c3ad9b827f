"""Exact shortest paths in compiled code: A* as Dijkstra on reduced edge weights (ALT heuristic).

``networkx.astar_path`` runs in Python: about 860 ms per query on a 143 k-node three-storey graph.
``scipy.sparse.csgraph.dijkstra`` is compiled but has no heuristic, so A* is expressed through it: with a
consistent heuristic ``h`` (a lower bound of the distance to the goal that changes along an edge by at most
the edge's length), Dijkstra on the weights ``w(u, v) - h(u) + h(v) >= 0`` settles nodes in A*'s order, and
its ``limit`` bounds the search to the nodes A* would expand. ``h`` is the larger of the straight-line
distance and the landmark bound ``|d(L, goal) - d(L, v)|`` (ALT: Goldberg & Harrenstein 2005) over a few
landmarks per profile (the stair ends and far corners), which steers searches between storeys to the stairs
instead of flooding every floor. Measured on that graph (bench/routing.py, 200 pairs): Dijkstra balls
p95 128 ms, straight-line A* 67 ms, with 8 landmarks 42 ms (search alone).
Closures only remove edges, so the landmark distances of the open graph remain lower bounds.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

#: distances standing in for "unreachable from this landmark" (keeps the reduced weights finite)
FAR_M = 1e6
#: landmarks a query's heuristic uses per goal (the tightest at its start)
LANDMARKS_PER_QUERY = 3
#: reduced weights are clipped to this (rounding of float32 edge lengths; scipy drops zero weights)
MIN_REDUCED_M = 1e-9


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


def heuristic(
    xyz_t: np.ndarray, landmarks: np.ndarray, goals: np.ndarray, start: int | None = None
) -> np.ndarray:
    """(n,) lower bound of the distance from every node to the nearest of ``goals`` (0 at each goal).

    ``xyz_t`` (3, n) float64 node positions by coordinate (contiguous rows: the passes over all nodes
    run on contiguous memory, in place where they can; this runs on every query). With ``start``, only
    the ``LANDMARKS_PER_QUERY`` landmarks with the tightest bound at the start are used per goal (the
    others add little there and cost a pass over all nodes each; any subset is still a consistent bound).
    """
    h = np.full(xyz_t.shape[1], np.inf)
    for goal in goals:
        delta = xyz_t - xyz_t[:, goal, None]
        delta *= delta
        bound = np.sqrt(delta.sum(axis=0))
        to_goal = landmarks[:, goal]
        usable = np.flatnonzero(to_goal < FAR_M)
        if start is not None and len(usable) > LANDMARKS_PER_QUERY:
            at_start = landmarks[usable, start]
            gain = np.where(at_start < FAR_M, np.abs(at_start - to_goal[usable]), -1.0)
            usable = usable[np.argsort(gain)[-LANDMARKS_PER_QUERY:]]
        if len(usable):
            spread = landmarks[usable] - to_goal[usable, None]
            np.abs(spread, out=spread)
            np.maximum(bound, spread.max(axis=0), out=bound)
        np.minimum(h, bound, out=h)
    return h


def _walk_back(predecessors: np.ndarray, node: int) -> list[int]:
    """Nodes from ``node`` back to the search source along ``predecessors``."""
    chain = [node]
    while predecessors[chain[-1]] >= 0:
        chain.append(int(predecessors[chain[-1]]))
    return chain


def shortest_path(
    csr: csr_matrix, row: np.ndarray, xyz_t: np.ndarray, landmarks: np.ndarray, start: int, goals: np.ndarray
) -> list[int] | None:
    """Nodes of a shortest path from ``start`` to the nearest of ``goals``, or None when none is reachable.

    Parameters
    ----------
    csr : (n, n) symmetric CSR of edge lengths, int32 indices; row : (nnz,) source node of each entry
    xyz_t : (3, n) float64 node positions by coordinate; landmarks : (k, n) from :func:`landmark_distances`
    start : int; goals : (g,) int64

    Every goal has ``h = 0``, so its reduced distance is its true distance less ``h(start)``: the first goal
    within the limit is the nearest one.
    """
    h = heuristic(xyz_t, landmarks, goals, start)
    reduced = csr.data - h.take(row)
    reduced += h.take(csr.indices)
    np.maximum(reduced, MIN_REDUCED_M, out=reduced)
    graph = csr_matrix((reduced, csr.indices, csr.indptr), shape=csr.shape)
    limit, reached = 0.05 * float(h[start]) + 1.0, -1
    while True:
        distance, predecessors = dijkstra(graph, indices=start, limit=limit, return_predecessors=True)
        best = int(goals[np.argmin(distance[goals])])
        if np.isfinite(distance[best]):
            return _walk_back(predecessors, best)[::-1]
        if not np.isfinite(limit):
            return None
        count = int(np.isfinite(distance).sum())
        # a search that stopped growing may still have a frontier beyond one long edge: finish it unbounded
        reached, limit = count, np.inf if count == reached else limit * 3

"""Exact shortest paths from precomputed portal tables: no pass over the whole graph per query.

A layer is one walkable surface (a storey floor, a stair flight, a landing). Every path between two
layers crosses an edge joining two layers, so it passes through one end of that edge. The *portals* are a
vertex cover of those crossing edges (per pair of layers, the side with fewer distinct nodes: a few dozen
nodes at the feet and heads of the flights). One Dijkstra from each portal over the profile's whole graph,
paid once per profile, gives distances ``D`` (P, n) and shortest-path trees, so

* start and goal on different layers: ``d(s, t) = min_p D[p, s] + D[p, t]``, the path read off tree p;
* start and goal on one layer: the shortest path either stays on the layer (an A* kept on that layer,
  bounded by the portal distance) or leaves it and so passes a portal: the smaller wins.

Several goals are one vectorised minimum over portals and goals. The tables hold the open graph: routes
with closures search the graph without the closed nodes instead (:mod:`app.routing.search`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from app.routing.search import SearchGraph, walk_back

#: portals per Dijkstra call while the tables are built (bounds the float64 scratch to 16 x n)
PORTAL_BATCH = 16
#: relative slack on the portal bound given to a layer's search (float32 table rounding)
BOUND_SLACK = 1e-6


@dataclass(frozen=True)
class PortalTables:
    """Portal distance tables of one profile's graph."""

    portals: np.ndarray  # (P,) int64 portal node ids
    distance_m: np.ndarray  # (P, n) float32 shortest distance from each portal (inf: unreachable)
    predecessor: np.ndarray  # (P, n) int32 previous node on the path from the portal (-1: none)
    node_layer: np.ndarray  # (n,) int64 layer of every node

    @property
    def nbytes(self) -> int:
        """Memory of the tables [bytes]."""
        return int(self.distance_m.nbytes + self.predecessor.nbytes)


def portal_nodes(row: np.ndarray, col: np.ndarray, node_layer: np.ndarray) -> np.ndarray:
    """(P,) int64 sorted vertex cover of the directed edges ``row -> col`` that join two layers.

    Per unordered pair of layers, the ends on the side with fewer distinct nodes.

    >>> portal_nodes(np.array([0, 1, 2, 5]), np.array([5, 5, 5, 0]), np.array([0, 0, 0, 0, 0, 1]))
    array([5])
    """
    cross = node_layer[row] != node_layer[col]
    a, b = row[cross], col[cross]
    low_first = node_layer[a] < node_layer[b]
    lo, hi = np.where(low_first, a, b), np.where(low_first, b, a)
    pair = np.column_stack([node_layer[lo], node_layer[hi]])
    chosen = []
    for key in np.unique(pair, axis=0):  # one per pair of layers that meet (a handful)
        on = np.all(pair == key, axis=1)
        lo_nodes, hi_nodes = np.unique(lo[on]), np.unique(hi[on])
        chosen.append(lo_nodes if len(lo_nodes) <= len(hi_nodes) else hi_nodes)
    return np.unique(np.concatenate(chosen)).astype(np.int64) if chosen else np.zeros(0, np.int64)


def build_portal_tables(
    csr: csr_matrix, row: np.ndarray, node_layer: np.ndarray, max_bytes: float = np.inf
) -> PortalTables | None:
    """Portal tables of the symmetric edge-length CSR ``csr`` (n, n) whose entries start at ``row``, or
    None when they would take more than ``max_bytes``.

    Costs P full Dijkstra runs (P the portal count) and 8 P n bytes.
    """
    layer = np.asarray(node_layer, np.int64)
    portals = portal_nodes(row, csr.indices, layer)
    n = csr.shape[0]
    if 8.0 * len(portals) * n > max_bytes:
        return None
    distance = np.empty((len(portals), n), np.float32)
    predecessor = np.empty((len(portals), n), np.int32)
    for first in range(0, len(portals), PORTAL_BATCH):
        batch = portals[first : first + PORTAL_BATCH]
        d, p = dijkstra(csr, indices=batch, return_predecessors=True)
        distance[first : first + len(batch)] = d
        predecessor[first : first + len(batch)] = np.maximum(p, -1)
    return PortalTables(portals, distance, predecessor, layer)


def table_path(tables: PortalTables, search: SearchGraph, start: int, goals: np.ndarray) -> np.ndarray | None:
    """(k,) int64 nodes of a shortest path from ``start`` to the nearest of ``goals`` (g,) int64 on the
    profile graph ``search`` the tables were built on, or None if none is reachable. Exact (the module
    docstring says why); ties between equally short paths go either way."""
    t, goals = tables, np.asarray(goals, np.int64)
    best, path = np.inf, None
    if len(t.portals):
        via = t.distance_m[:, start, None].astype(np.float64) + t.distance_m[:, goals]  # (P, g)
        p, g = np.unravel_index(int(np.argmin(via)), via.shape)
        if np.isfinite(via[p, g]):
            best = float(via[p, g])
            tree = t.predecessor[p]
            path = np.concatenate([walk_back(tree, start), walk_back(tree, goals[g])[::-1][1:]])
    layer = int(t.node_layer[start])
    local_goals = goals[t.node_layer[goals] == layer]
    if len(local_goals):
        local = search.path(start, local_goals, layer=layer, limit_m=best * (1 + BOUND_SLACK) + BOUND_SLACK)
        if local is not None and (local[1] < best * (1 - BOUND_SLACK) or path is None):
            path = local[0]
    return path

"""The graph as one profile may use it: corner edges added, edges filtered, landmarks precomputed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from app.frame import count_cells, nearest_grid_lines
from app.graph.types import EDGE_FLOOR, EDGE_STAIR, NODE_FLOOR, ClearanceRaster, NavGraph
from app.profiles import ActorProfile
from app.routing.search import SearchGraph, landmark_distances

#: landmarks per profile: one per pair of layers that meet (stair ends), then far corners (farthest point)
LANDMARKS = 8


@dataclass(frozen=True)
class ProfileGraph:
    """The graph as ``profile`` may use it: a symmetric CSR of allowed edges and its components."""

    csr: csr_matrix
    row: np.ndarray  # (nnz,) int32 source node of each CSR entry
    node_allowed: np.ndarray  # (n,) bool
    component: np.ndarray  # (n,) int64 connected component per node, -1 where not allowed
    landmarks: np.ndarray  # (LANDMARKS, n) float64 distances from the landmark nodes
    search: SearchGraph  # the same graph for the compiled A*


def symmetric_csr(src: np.ndarray, dst: np.ndarray, length_m: np.ndarray, n: int) -> csr_matrix:
    # both directions stored: dijkstra(directed=True) then skips the per-call symmetrisation
    return csr_matrix(
        (
            np.concatenate([length_m, length_m]).astype(np.float64),
            (np.concatenate([src, dst]), np.concatenate([dst, src])),
        ),
        shape=(n, n),
    )


def csr_rows(csr: csr_matrix) -> np.ndarray:
    """(nnz,) int32 row of every stored entry (the source node of each directed edge)."""
    return np.repeat(np.arange(csr.shape[0], dtype=np.int32), np.diff(csr.indptr))


def profile_filter(graph: NavGraph, edges: Edges, profile: ActorProfile) -> tuple[np.ndarray, np.ndarray]:
    """The nodes and edges ``profile`` may use: width/2 <= clearance, height <= headroom, step <= the
    profile's largest step, stairs only when allowed. The one filter of the router and the viewer's page.

    Returns
    -------
    allowed : (n,) bool
        Nodes the actor fits on.
    index : (k,) int64
        Indices into ``edges`` of the edges it may use.
    """
    g, e, eps = graph, edges, 1e-6
    allowed = (g.node_clearance_m >= profile.radius_m - eps) & (g.node_headroom_m >= profile.height_m - eps)
    if not profile.stairs_allowed:
        allowed &= g.node_kind == NODE_FLOOR
    edge_ok = (
        allowed[e.src]
        & allowed[e.dst]
        & (e.step_m <= profile.max_step_m + eps)
        & (e.clearance_m >= profile.radius_m - eps)
        & (e.headroom_m >= profile.height_m - eps)
    )
    if not profile.stairs_allowed:
        edge_ok &= e.kind == EDGE_FLOOR
    return allowed, np.flatnonzero(edge_ok)


def profile_components(graph: NavGraph, profile: ActorProfile) -> np.ndarray:
    """(n,) int64 connected component of every node for ``profile`` (corner edges included), -1 where the
    actor does not fit: which nodes it can walk between, without the landmarks a router needs."""
    return _allowed_components(graph, with_corner_edges(graph), profile)[2]


def _allowed_components(graph: NavGraph, edges: Edges,
                        profile: ActorProfile) -> tuple[np.ndarray, csr_matrix, np.ndarray]:
    """The edges ``profile`` may use (indices into ``edges``), their symmetric CSR and the components."""
    allowed, index = profile_filter(graph, edges, profile)
    csr = symmetric_csr(edges.src[index], edges.dst[index], edges.length_m[index], graph.n_nodes)
    _, labels = connected_components(csr, directed=True, connection="weak")
    return index, csr, np.where(allowed, labels, -1).astype(np.int64)


def filter_for_profile(graph: NavGraph, edges: Edges, profile: ActorProfile) -> ProfileGraph:
    """The graph as ``profile`` may use it (:func:`profile_filter`), with components and landmarks.

    The landmark distances (a few full Dijkstra runs) are paid here once per profile, so queries are cheap.
    """
    g, e = graph, edges
    index, csr, component = _allowed_components(g, e, profile)
    # seed landmarks where layers meet (stair feet and heads): routes between storeys pass there
    crossing = index[g.node_layer[e.src[index]] != g.node_layer[e.dst[index]]]
    pairs = np.column_stack([g.node_layer[e.src[crossing]], g.node_layer[e.dst[crossing]]])
    _, first = np.unique(np.sort(pairs, axis=1), axis=0, return_index=True)
    seeds = e.src[crossing[np.sort(first)]]
    landmarks = landmark_distances(csr, seeds, max(LANDMARKS, len(seeds)))
    search = SearchGraph.from_csr(csr, g.node_xyz, g.node_layer, landmarks)
    return ProfileGraph(csr, csr_rows(csr), component >= 0, component, landmarks, search)


@dataclass(frozen=True)
class Edges:
    """The graph's edges plus corner-touching neighbours, as the arrays the profile filter reads."""

    src: np.ndarray
    dst: np.ndarray
    length_m: np.ndarray
    kind: np.ndarray
    step_m: np.ndarray
    clearance_m: np.ndarray
    headroom_m: np.ndarray


def with_corner_edges(graph: NavGraph) -> Edges:
    """Add edges between nodes of one layer whose footprints touch only at a corner.

    Face-adjacent edges alone measure paths like a rook: two routes round an obstacle can tie although
    one is much shorter in the plane, and string pulling cannot swap sides of an obstacle afterwards.
    Corner edges make the metric octile (within 8 % of Euclidean), so A* picks the right side. The segment
    between two corner-touching centres passes through the shared corner, inside both footprints, so the
    conservative node clearance still bounds it.
    """
    pairs: list[np.ndarray] = []
    for r, raster in enumerate(graph.clearance_rasters):
        owner = _paint(graph, np.flatnonzero(graph.node_layer == r), raster)
        for dy in (1, -1):
            a = owner[:-1, max(0, -dy) : owner.shape[1] - max(0, dy)]
            b = owner[1:, max(0, dy) : owner.shape[1] - max(0, -dy)]
            ok = (a >= 0) & (b >= 0) & (a != b)
            pairs.append(np.column_stack([np.minimum(a[ok], b[ok]), np.maximum(a[ok], b[ok])]))
    touching = np.unique(np.concatenate(pairs or [np.empty((0, 2), np.int64)]), axis=0)
    half = graph.node_size_m.astype(np.float64) / 2
    lo, hi = graph.node_xyz[:, :2] - half[:, None], graph.node_xyz[:, :2] + half[:, None]
    u, v = touching[:, 0], touching[:, 1]
    overlap = np.minimum(hi[u], hi[v]) - np.maximum(lo[u], lo[v])
    corner = touching[np.all(overlap <= 1e-6, axis=1)]  # faces that touch are the builder's to join or not
    u, v = corner[:, 0], corner[:, 1]
    delta = graph.node_xyz[u] - graph.node_xyz[v]
    kind = np.where(graph.node_kind[u] == NODE_FLOOR, EDGE_FLOOR, EDGE_STAIR).astype(np.int8)

    def cat(existing: np.ndarray, extra: np.ndarray) -> np.ndarray:
        return np.concatenate([existing, extra.astype(existing.dtype)])

    return Edges(
        cat(graph.edge_src, u),
        cat(graph.edge_dst, v),
        cat(graph.edge_length_m, np.linalg.norm(delta, axis=1)),
        cat(graph.edge_kind, kind),
        cat(graph.edge_step_m, np.abs(delta[:, 2])),
        cat(graph.edge_clearance_m, np.minimum(graph.node_clearance_m[u], graph.node_clearance_m[v])),
        cat(graph.edge_headroom_m, np.minimum(graph.node_headroom_m[u], graph.node_headroom_m[v])),
    )


def _paint(graph: NavGraph, nodes: np.ndarray, raster: ClearanceRaster) -> np.ndarray:
    """(nx, ny) int64 raster of the node covering each cell of ``raster`` (-1 none)."""
    owner = np.full(raster.shape, -1, np.int64)
    sizes = graph.node_size_m[nodes].astype(np.float64)
    for size in np.unique(sizes):  # one stencil per octree level
        of_size = nodes[sizes == size]
        k = count_cells(size, raster.cell_m, minimum=1)
        corner = nearest_grid_lines(graph.node_xyz[of_size, :2] - size / 2, raster.origin_xy_m, raster.cell_m)
        a, b = (g.ravel() for g in np.meshgrid(np.arange(k), np.arange(k), indexing="ij"))
        ix = (corner[:, 0, None].astype(np.int64) + a).ravel()
        iy = (corner[:, 1, None].astype(np.int64) + b).ravel()
        ok = (ix >= 0) & (iy >= 0) & (ix < owner.shape[0]) & (iy < owner.shape[1])
        owner[ix[ok], iy[ok]] = np.repeat(of_size, k * k)[ok]
    return owner

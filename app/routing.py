"""Multi-storey routing for an actor profile on a building's navigation graph.

One :class:`NavGraph` serves every profile: :class:`Router` filters it per profile (clearance, headroom,
stairs, step) into a cached sparse graph, snaps query points to the storey under them, finds the shortest
path (to the nearest of several targets if asked) with goal-bounded Dijkstra searches, removes closed space
(boxes or polygons, e.g. a fire zone) and pulls the path taut on the clearance rasters so it runs straight
where the body fits instead of zig-zagging through node centres. All coordinates are in the local frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from app.errors import NoRoute, OutsideBuilding
from app.graph.types import (
    EDGE_FLOOR,
    EDGE_STAIR,
    NODE_FLOOR,
    NODE_STAIR,
    ClearanceRaster,
    NavGraph,
    load_npz,
)
from app.profiles import ActorProfile

#: sliding passes and bisection steps that move pulled vertices onto the taut line
TIGHTEN_PASSES = 1
TIGHTEN_STEPS = 4
#: a query point may lie this far above the walking surface it is snapped to (a hand on a rail, an eye)
SNAP_ABOVE_SURFACE_M = 2.5
#: or this far below it (a floor height read off a drawing)
SNAP_BELOW_SURFACE_M = 0.3
#: a point this close to walkable space counts as on it (walls are drawn from scanned faces)
SNAP_HORIZONTAL_TOLERANCE_M = 0.10
#: how far along the walkable surface a point may be moved to reach space where the actor fits
SNAP_SEARCH_M = 1.5
#: heading changes below this are not worth a turn instruction
MIN_TURN_DEG = 25.0
#: legs shorter than this do not get their own "go" instruction
MIN_LEG_M = 2.0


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


@dataclass(frozen=True)
class Route:
    """A route for one actor; ``xyz`` (k, 3) float64 local vertices on the walking surface."""

    xyz: np.ndarray
    vertex_kind: np.ndarray
    """(k,) int8 NODE_FLOOR / NODE_STAIR of the surface under each vertex."""
    vertex_storey: np.ndarray
    """(k,) int16 storey of each vertex (stairs: the lower storey of the flight)."""
    length_m: float
    storeys: tuple[int, ...]
    """Storeys whose floors the route walks on, in order."""
    uses_stairs: bool
    min_clearance_m: float
    walking_time_s: float
    steps: tuple[str, ...]
    target_index: int
    """Which of the requested targets the route reaches (0 for a single target)."""


@dataclass(frozen=True)
class _ProfileGraph:
    """The graph as ``profile`` may use it: a symmetric CSR of allowed edges and its components."""

    csr: csr_matrix
    node_allowed: np.ndarray  # (n,) bool
    component: np.ndarray  # (n,) int64 connected component per node, -1 where not allowed
    edge_index: np.ndarray  # (k,) indices into the router's edge arrays of the allowed edges


def _symmetric_csr(src: np.ndarray, dst: np.ndarray, length_m: np.ndarray, n: int) -> csr_matrix:
    # both directions stored: dijkstra(directed=True) then skips the per-call symmetrisation
    return csr_matrix(
        (
            np.concatenate([length_m, length_m]).astype(np.float64),
            (np.concatenate([src, dst]), np.concatenate([dst, src])),
        ),
        shape=(n, n),
    )


def _walk_back(predecessors: np.ndarray, node: int) -> list[int]:
    """Nodes from ``node`` back to the search source along ``predecessors``."""
    chain = [node]
    while predecessors[chain[-1]] >= 0:
        chain.append(int(predecessors[chain[-1]]))
    return chain


class Router:
    """Routes on one building's :class:`NavGraph` for any profile; filtered graphs are cached per profile.

    Searches run in compiled code (``scipy.sparse.csgraph.dijkstra``) on balls that grow from the query
    points until the answer is provably shortest, so a query explores little more than the region the
    route could pass through.
    """

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self._profiles: dict[ActorProfile, _ProfileGraph] = {}
        self._fit_cache: dict[tuple[ActorProfile, int], np.ndarray] = {}
        self._edges = _with_corner_edges(graph)
        self._max_edge_m = float(self._edges.length_m.max(initial=0.0))
        self._tree = cKDTree(graph.node_xyz[:, :2])
        self._max_half_m = float(graph.node_size_m.max(initial=0.0)) / 2

    @functools.cached_property
    def _full_csr(self) -> csr_matrix:
        """Every walkable node and edge, for snapping along the surface (never through walls)."""
        e = self._edges
        return _symmetric_csr(e.src, e.dst, e.length_m, self.graph.n_nodes)

    def profile_graph(self, profile: ActorProfile) -> _ProfileGraph:
        """The graph filtered for ``profile`` (cached)."""
        if profile not in self._profiles:
            g, e, eps = self.graph, self._edges, 1e-6
            allowed = (g.node_clearance_m >= profile.radius_m - eps) & (
                g.node_headroom_m >= profile.height_m - eps
            )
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
            index = np.flatnonzero(edge_ok)
            csr = _symmetric_csr(e.src[index], e.dst[index], e.length_m[index], g.n_nodes)
            _, labels = connected_components(csr, directed=True, connection="weak")
            component = np.where(allowed, labels, -1).astype(np.int64)
            self._profiles[profile] = _ProfileGraph(csr, allowed, component, index)
        return self._profiles[profile]

    def snap(
        self, xyz: np.ndarray, profile: ActorProfile, closed: np.ndarray | None = None
    ) -> tuple[int, bool]:
        """Nearest node where ``profile`` fits, on the walkable surface under the point ``xyz`` (3,).

        Returns the node index and whether the point itself lies on that node's footprint.

        Raises
        ------
        OutsideBuilding
            No walkable surface lies under the point (outside the building, in a wall or an obstacle).
        NoRoute
            The surface under the point has no space for the actor within ``SNAP_SEARCH_M``.
        """
        g = self.graph
        point = np.asarray(xyz, np.float64)
        near = np.asarray(
            self._tree.query_ball_point(point[:2], self._max_half_m + SNAP_HORIZONTAL_TOLERANCE_M, p=np.inf),
            np.int64,
        )
        offset = np.abs(g.node_xyz[near, :2] - point[:2]).max(axis=1) - g.node_size_m[near] / 2
        below = point[2] - g.node_xyz[near, 2]
        keep = (
            (offset <= SNAP_HORIZONTAL_TOLERANCE_M)
            & (below >= -SNAP_BELOW_SURFACE_M)
            & (below <= SNAP_ABOVE_SURFACE_M)
        )
        if not keep.any():
            lo, hi = g.node_xyz.min(axis=0), g.node_xyz.max(axis=0)
            inside = bool(
                np.all(point[:2] >= lo[:2])
                and np.all(point[:2] <= hi[:2])
                and lo[2] - SNAP_BELOW_SURFACE_M <= point[2] <= hi[2] + SNAP_ABOVE_SURFACE_M
            )
            where = "in a wall or an obstacle" if inside else "outside the building"
            raise OutsideBuilding(
                f"point ({point[0]:.2f}, {point[1]:.2f}, {point[2]:.2f}) is {where}: "
                f"no walkable surface under it"
            )
        near, offset, below = near[keep], offset[keep], below[keep]
        # the highest surface below the point is the one it stands on; the closest footprint among those
        top = np.flatnonzero(below <= below.min() + 0.05)
        pick = top[np.argmin(offset[top])]
        node = int(near[pick])
        usable = self.profile_graph(profile).node_allowed
        if closed is not None:
            usable = usable & ~closed
        if usable[node]:
            return node, bool(offset[pick] <= 0)
        distance = dijkstra(self._full_csr, indices=node, limit=SNAP_SEARCH_M)
        distance[~usable] = np.inf
        if not np.isfinite(distance).any():
            raise NoRoute(
                f"no space for a {profile.name} (width {profile.width_m} m, height "
                f"{profile.height_m} m) within {SNAP_SEARCH_M} m of ({point[0]:.2f}, {point[1]:.2f},"
                f" {point[2]:.2f})"
            )
        return int(np.argmin(distance)), False

    def route(
        self,
        start_xyz: np.ndarray,
        targets_xyz: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...] = (),
        *,
        smooth: bool = True,
    ) -> Route:
        """Shortest route from ``start_xyz`` (3,) to the nearest of ``targets_xyz`` ((3,) or (t, 3)).

        ``smooth=False`` keeps every node centre of the graph path (for comparisons).

        Raises
        ------
        OutsideBuilding
            A query point is outside the building or inside a wall.
        NoRoute
            No target can be reached by ``profile`` (the message says why).
        """
        g, pg = self.graph, self.profile_graph(profile)
        targets = np.atleast_2d(np.asarray(targets_xyz, np.float64))
        closed, csr = None, pg.csr
        if closures:
            closed = closed_mask(
                g.node_xyz,
                g.node_size_m.astype(np.float64) / 2,
                closures,
                radius_m=profile.radius_m,
                height_m=profile.height_m,
            )
            e = pg.edge_index[
                ~(closed[self._edges.src[pg.edge_index]] | closed[self._edges.dst[pg.edge_index]])
            ]
            csr = _symmetric_csr(self._edges.src[e], self._edges.dst[e], self._edges.length_m[e], g.n_nodes)
        start, start_on = self.snap(start_xyz, profile, closed)
        snapped = self._snap_targets(targets, profile, closed)
        goals = np.array(
            sorted({n for n, _ in snapped if n >= 0 and pg.component[n] == pg.component[start]}), np.int64
        )
        if len(goals) == 0:
            raise NoRoute(self._reason(start, next(n for n, _ in snapped if n >= 0), profile))
        path = self._search(csr, start, goals)
        if path is None:
            raise NoRoute(f"every path for a {profile.name} is blocked by the closed areas")
        if len(path) == 1:  # both points on one node: still a line from one to the other
            path = path * 2
        target_index = next(i for i, (n, _) in enumerate(snapped) if n == path[-1])
        end_on = snapped[target_index][1]
        return self._finish(
            path,
            profile,
            closures,
            start_xyz if start_on else None,
            targets[target_index] if end_on else None,
            target_index,
            smooth,
        )

    def _search(self, csr: csr_matrix, start: int, goals: np.ndarray) -> list[int] | None:
        """Shortest path from ``start`` to the nearest goal, or None when closures cut them apart.

        Edge lengths are 3D distances, so the straight line bounds every path from below. One goal: balls
        of radius ``rho`` round start and goal; the best meeting node is exact once its total is at most
        ``2 (rho - longest edge)`` (the true path's middle lies in both balls). Several goals: one ball
        round the start; any goal inside it is reached by an exact shortest path.
        """
        xyz = self.graph.node_xyz
        lower = float(np.linalg.norm(xyz[goals] - xyz[start], axis=1).min())
        pad = self._max_edge_m
        rho = (0.6 * lower if len(goals) == 1 else 1.2 * lower) + 2 * pad + 0.5
        reached = -1
        while True:
            if len(goals) == 1:
                distance, predecessors = dijkstra(
                    csr, indices=[start, int(goals[0])], limit=rho, return_predecessors=True
                )
                total = distance[0] + distance[1]
                middle = int(np.argmin(total))
                if total[middle] <= 2 * (rho - pad):
                    return _walk_back(predecessors[0], middle)[::-1] + _walk_back(predecessors[1], middle)[1:]
                count = int(np.isfinite(distance).sum())
            else:
                distance, predecessors = dijkstra(csr, indices=start, limit=rho, return_predecessors=True)
                best = int(goals[np.argmin(distance[goals])])
                if np.isfinite(distance[best]):
                    return _walk_back(predecessors, best)[::-1]
                count = int(np.isfinite(distance).sum())
            if count == reached:  # the balls stopped growing: nothing more can be reached
                return None
            reached, rho = count, rho * 1.6

    def _snap_targets(
        self, targets: np.ndarray, profile: ActorProfile, closed: np.ndarray | None
    ) -> list[tuple[int, bool]]:
        """Snap every target; with several, one without space for the actor is skipped (node -1)."""
        if len(targets) == 1:
            return [self.snap(targets[0], profile, closed)]
        snapped = []
        for target in targets:
            try:
                snapped.append(self.snap(target, profile, closed))
            except NoRoute:
                snapped.append((-1, False))
        if all(n < 0 for n, _ in snapped):
            raise NoRoute(f"none of the {len(targets)} targets has space for a {profile.name}")
        return snapped

    def _reason(self, start: int, goal: int, profile: ActorProfile) -> str:
        g = self.graph
        if not profile.stairs_allowed and g.node_storey[start] != g.node_storey[goal]:
            return (
                f"the target is on storey {g.node_storey[goal]} and a {profile.name} cannot use stairs "
                f"(no ramp or lift reaches it)"
            )
        return (
            f"no passage wide and high enough for a {profile.name} (width {profile.width_m} m, height "
            f"{profile.height_m} m, step {profile.max_step_m} m) connects the points"
        )

    def _finish(
        self,
        path: list[int],
        profile: ActorProfile,
        closures: tuple[Closure, ...],
        start_xy: np.ndarray | None,
        end_xy: np.ndarray | None,
        target_index: int,
        smooth: bool,
    ) -> Route:
        g = self.graph
        nodes = np.asarray(path, np.int64)
        xyz = g.node_xyz[nodes].copy()
        # the route begins and ends at the query points themselves when they stand on usable space
        if start_xy is not None:
            xyz[0, :2] = np.asarray(start_xy)[:2]
        if end_xy is not None:
            xyz[-1, :2] = np.asarray(end_xy)[:2]
        if smooth:
            keep, segment_clearance = self._pull_string(nodes, xyz, profile, closures)
            xyz, nodes = xyz[keep], nodes[keep]
            segment_clearance = self._tighten(nodes, xyz, segment_clearance, profile, closures)
        else:
            segment_clearance = [
                self._edge_clearance(a, b) for a, b in zip(nodes[:-1], nodes[1:], strict=True)
            ]
        kind, storey = g.node_kind[nodes], g.node_storey[nodes]
        seg = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        on_stairs = (kind[:-1] == NODE_STAIR) | (kind[1:] == NODE_STAIR)
        time_s = float(
            np.sum(np.where(on_stairs, seg / profile.stair_speed_mps, seg / profile.walking_speed_mps))
        )
        floor_storeys = storey[kind == NODE_FLOOR]
        visited = tuple(int(s) for i, s in enumerate(floor_storeys) if i == 0 or s != floor_storeys[i - 1])
        min_clearance = (
            float(min(segment_clearance)) if segment_clearance else float(g.node_clearance_m[nodes].min())
        )
        return Route(
            xyz=xyz,
            vertex_kind=kind,
            vertex_storey=storey,
            length_m=float(seg.sum()),
            storeys=visited,
            uses_stairs=bool(np.any(kind == NODE_STAIR)),
            min_clearance_m=min_clearance,
            walking_time_s=time_s,
            steps=turn_by_turn(xyz, kind, storey),
            target_index=target_index,
        )

    def _pull_string(
        self, nodes: np.ndarray, xyz: np.ndarray, profile: ActorProfile, closures: tuple[Closure, ...]
    ) -> tuple[np.ndarray, list[float]]:
        """Greedy line-of-sight shortcuts within each run of vertices on one layer.

        From each kept vertex the farthest visible vertex of the run is found by galloping (1, 2, 4, ...
        ahead) and then bisecting, so a path of n vertices costs O(log n) sight lines per kept vertex.
        Returns the indices of the vertices kept and the minimum clearance of every kept segment.
        """
        layer = self.graph.node_layer[nodes]
        run_end = np.empty(len(nodes), np.int64)  # last index of the run of equal layers holding each vertex
        breaks = np.flatnonzero(np.diff(layer) != 0)
        run_end[:] = np.append(breaks, len(nodes) - 1)[np.searchsorted(breaks, np.arange(len(nodes)))]
        keep, clearance = [0], []
        i = 0
        while i < len(nodes) - 1:
            best_j, best = i + 1, self._edge_clearance(nodes[i], nodes[i + 1])

            def seen(j: int, i: int = i) -> float | None:
                return self._line_of_sight(int(layer[i]), xyz[i], xyz[j], profile, closures)

            last, step = i + 1, 1
            while last + step <= run_end[i] and (c := seen(last + step)) is not None:
                last, best_j, best, step = last + step, last + step, c, step * 2
            step //= 2
            while step >= 1:
                if last + step <= run_end[i] and (c := seen(last + step)) is not None:
                    last, best_j, best = last + step, last + step, c
                step //= 2
            keep.append(best_j)
            clearance.append(best)
            i = best_j
        return np.asarray(keep), clearance

    def _tighten(
        self,
        nodes: np.ndarray,
        xyz: np.ndarray,
        clearance: list[float],
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> list[float]:
        """Slide each inner vertex (in place) towards the chord of its neighbours while both sight lines hold.

        Pulled vertices sit on node centres, which near a corner may lie a cell or a large node away from
        the taut line; bisecting along the move puts them where the body just clears the corner.
        """
        layer = self.graph.node_layer[nodes]
        for _ in range(TIGHTEN_PASSES):
            for k in range(1, len(xyz) - 1):
                if not layer[k - 1] == layer[k] == layer[k + 1]:
                    continue
                a, v, b = xyz[k - 1], xyz[k].copy(), xyz[k + 1]
                chord = b[:2] - a[:2]
                t = np.clip(np.dot(v[:2] - a[:2], chord) / max(float(np.dot(chord, chord)), 1e-12), 0.0, 1.0)
                target = a[:2] + t * chord
                lo, hi = 0.0, 1.0
                for step in range(TIGHTEN_STEPS + 1):
                    mid = 1.0 if step == 0 else (lo + hi) / 2  # the chord itself first: drops the vertex
                    candidate = self._on_surface(int(layer[k]), v[:2] + mid * (target - v[:2]), v[2])
                    seen_a = self._line_of_sight(int(layer[k]), a, candidate, profile, closures)
                    seen_b = (
                        None
                        if seen_a is None
                        else self._line_of_sight(int(layer[k]), candidate, b, profile, closures)
                    )
                    if seen_a is None or seen_b is None:
                        hi = mid
                        continue
                    lo, xyz[k], clearance[k - 1], clearance[k] = mid, candidate, seen_a, seen_b
                    if mid == 1.0:
                        break
        return clearance

    def _on_surface(self, raster_id: int, xy: np.ndarray, fallback_z: float) -> np.ndarray:
        """(3,) point at ``xy`` on the layer's walking surface (``fallback_z`` off the raster)."""
        raster = self.graph.clearance_rasters[raster_id]
        i, j = np.floor((xy - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        inside = 0 <= i < raster.shape[0] and 0 <= j < raster.shape[1]
        z = float(raster.surface_z_m[i, j]) if inside else math.nan
        return np.array([xy[0], xy[1], z if math.isfinite(z) else fallback_z])

    def _edge_clearance(self, a: int, b: int) -> float:  # min node clearance bounds the whole segment
        return float(min(self.graph.node_clearance_m[a], self.graph.node_clearance_m[b]))

    def _fits(self, raster_id: int, profile: ActorProfile) -> np.ndarray:
        """(nx, ny) bool cells of a layer where ``profile`` fits (cached per profile and layer)."""
        key = (profile, raster_id)
        if key not in self._fit_cache:
            raster, eps = self.graph.clearance_rasters[raster_id], 1e-6
            self._fit_cache[key] = (
                np.isfinite(raster.surface_z_m)
                & (raster.clearance_m >= profile.radius_m - eps)
                & (raster.headroom_m >= profile.height_m - eps)
            )
        return self._fit_cache[key]

    def _line_of_sight(
        self,
        raster_id: int,
        a: np.ndarray,
        b: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
    ) -> float | None:
        """Minimum clearance along the straight line a-b if the actor fits all along it, else None.

        Samples every half cell: each must be walkable with clearance and headroom for the body, the surface
        may not jump by more than the actor's step between samples, and the body may not touch a closure.
        """
        raster = self.graph.clearance_rasters[raster_id]
        n = max(2, int(math.ceil(math.dist(a[:2], b[:2]) / (raster.cell_m / 2))) + 1)
        t = np.arange(n) / (n - 1)
        x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        ix = np.floor((x - raster.origin_xy_m[0]) / raster.cell_m).astype(np.int64)
        iy = np.floor((y - raster.origin_xy_m[1]) / raster.cell_m).astype(np.int64)
        if (
            min(ix[0], ix[-1], iy[0], iy[-1]) < 0
            or max(ix[0], ix[-1]) >= raster.shape[0]
            or max(iy[0], iy[-1]) >= raster.shape[1]
        ):
            return None  # a straight line leaves the box of its cells only at its ends
        if not self._fits(raster_id, profile)[ix, iy].all():
            return None
        surface = raster.surface_z_m[ix, iy]
        if np.abs(np.diff(surface)).max(initial=0.0) > profile.max_step_m + 1e-6:
            return None
        if (
            closures
            and closed_mask(
                np.column_stack([x, y, surface]),
                np.zeros(n),
                closures,
                radius_m=profile.radius_m,
                height_m=profile.height_m,
            ).any()
        ):
            return None
        return float(raster.clearance_m[ix, iy].min())


@dataclass(frozen=True)
class _Edges:
    """The graph's edges plus corner-touching neighbours, as the arrays the profile filter reads."""

    src: np.ndarray
    dst: np.ndarray
    length_m: np.ndarray
    kind: np.ndarray
    step_m: np.ndarray
    clearance_m: np.ndarray
    headroom_m: np.ndarray


def _with_corner_edges(graph: NavGraph) -> _Edges:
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

    return _Edges(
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
        k = max(1, int(round(size / raster.cell_m)))
        corner = np.round((graph.node_xyz[of_size, :2] - size / 2 - raster.origin_xy_m) / raster.cell_m)
        a, b = (g.ravel() for g in np.meshgrid(np.arange(k), np.arange(k), indexing="ij"))
        ix = (corner[:, 0, None].astype(np.int64) + a).ravel()
        iy = (corner[:, 1, None].astype(np.int64) + b).ravel()
        ok = (ix >= 0) & (iy >= 0) & (ix < owner.shape[0]) & (iy < owner.shape[1])
        owner[ix[ok], iy[ok]] = np.repeat(of_size, k * k)[ok]
    return owner


@functools.lru_cache(maxsize=8)
def _cached_router(path: str, _mtime_ns: int) -> Router:
    return Router(load_npz(Path(path)))


def load_router(graph_path: Path) -> Router:
    """The router of ``graph_path`` (``DIR/graph.npz``), cached per process until the file changes."""
    path = Path(graph_path).resolve()
    return _cached_router(str(path), path.stat().st_mtime_ns)


def turn_by_turn(xyz: np.ndarray, kind: np.ndarray, storey: np.ndarray) -> tuple[str, ...]:
    """Walking instructions for a route: "go 12 m", "turn left", "take the stairs up to storey 1", "arrive".

    Parameters
    ----------
    xyz : (k, 3) float64 route vertices; kind : (k,) NODE_FLOOR / NODE_STAIR; storey : (k,) int

    >>> turn_by_turn(np.array([[0.0, 0, 0], [10, 0, 0], [10, 5, 0]]), np.zeros(3, int), np.zeros(3, int))
    ('go 10 m', 'turn left', 'go 5 m', 'arrive')
    """
    steps: list[str] = []
    run_m, pending_deg = 0.0, 0.0
    heading: float | None = None
    i = 0
    while i < len(xyz) - 1:
        if kind[i] == NODE_STAIR or kind[i + 1] == NODE_STAIR:
            j = i + 1
            while j < len(xyz) - 1 and (kind[j] == NODE_STAIR or kind[j + 1] == NODE_STAIR):
                j += 1
            if run_m > 0:
                steps.append(f"go {max(1, round(run_m))} m")
            run_m, heading, pending_deg = 0.0, None, 0.0
            direction = "up" if xyz[j, 2] > xyz[i, 2] else "down"
            arrival = f" to storey {int(storey[j])}" if kind[j] == NODE_FLOOR else ""
            steps.append(f"take the stairs {direction}{arrival}")
            i = j
            continue
        delta = xyz[i + 1, :2] - xyz[i, :2]
        length = float(np.hypot(*delta))
        if length < 1e-9:  # a query point on its node centre
            i += 1
            continue
        new_heading = math.degrees(math.atan2(delta[1], delta[0]))
        if heading is not None:
            pending_deg += (new_heading - heading + 180.0) % 360.0 - 180.0
        heading = new_heading
        # short legs (rounding a corner in two vertices) fold their turn into the next long leg
        if length >= MIN_LEG_M:
            if abs(pending_deg) >= MIN_TURN_DEG and run_m > 0:
                side = "left" if pending_deg > 0 else "right"
                how = "slightly " if abs(pending_deg) < 45 else "sharply " if abs(pending_deg) > 135 else ""
                steps += [f"go {max(1, round(run_m))} m", f"turn {how}{side}"]
                run_m = 0.0
            pending_deg = 0.0
        run_m += length
        i += 1
    if run_m > 0:
        steps.append(f"go {max(1, round(run_m))} m")
    steps.append("arrive")
    return tuple(steps)

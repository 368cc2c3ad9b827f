"""Multi-storey routing for an actor profile on a building's navigation graph.

One :class:`NavGraph` serves every profile: :class:`Router` filters it per profile (clearance, headroom,
stairs, step) into a cached sparse graph, snaps query points to the storey under them, finds the shortest
path (to the nearest of several targets if asked) from per-profile portal tables (:mod:`app.routing.portals`;
A* in compiled code, :mod:`app.routing.search`, when closures change the graph),
removes closed space (boxes or polygons, e.g. a fire zone) and hands the path to
:class:`app.routing.route_shape.RouteShaper`, which pulls it taut on the clearance rasters so it runs straight
where the body fits instead of zig-zagging through node centres. Local frame throughout.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from app.errors import InvalidConfig, NoRoute, OutsideBuilding, RouteTooCostly
from app.graph.types import NavGraph, load_npz
from app.profiles import ActorProfile
from app.routing.closures import CLOSURE_BUDGET, Closure, closed_mask, closure_work
from app.routing.portals import PortalTables, build_portal_tables, table_path
from app.routing.profile_graph import ProfileGraph, filter_for_profile, symmetric_csr, with_corner_edges
from app.routing.route_shape import Route, RouteShaper
from app.routing.smoothing import Sight
from app.routing.snapping import NodeGrid

#: a query point may lie this far above the walking surface it is snapped to (a hand on a rail, an eye)
SNAP_ABOVE_SURFACE_M = 2.5
#: or this far below it (a floor height read off a drawing)
SNAP_BELOW_SURFACE_M = 0.3
#: a point this close to walkable space counts as on it (walls are drawn from scanned faces)
SNAP_HORIZONTAL_TOLERANCE_M = 0.10
#: how far along the walkable surface a point may be moved to reach space where the actor fits
SNAP_SEARCH_M = 1.5
#: a profile's portal tables are built at its second query without closures (the first one searches)
TABLES_AFTER_QUERIES = 2
#: largest portal tables of one profile [bytes]; a graph needing more (a huge uniform grid) is searched
MAX_TABLES_BYTES = 128e6


class Router:
    """Routes on one building's :class:`NavGraph` for any profile; filtered graphs are cached per profile.

    Each profile's graph is filtered once, with its landmark distances; from its second query on (or after
    :meth:`prepare`) its portal tables make a query a table look-up (:func:`app.routing.portals.table_path`)
    instead of an A* search in compiled code (:meth:`app.routing.search.SearchGraph.path`, still used with
    closures), plus smoothing on the rasters.
    """

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        self._profiles: dict[ActorProfile, ProfileGraph] = {}
        self._tables: dict[ActorProfile, PortalTables | None] = {}
        self._queries: dict[ActorProfile, int] = {}
        self._sight = Sight(graph)
        self._shaper = RouteShaper(graph, self._sight)
        self._edges = with_corner_edges(graph)
        self._nodes = NodeGrid.of(graph.node_xyz, graph.node_size_m)

    @functools.cached_property
    def _full_csr(self) -> csr_matrix:
        """Every walkable node and edge, for snapping along the surface (never through walls)."""
        e = self._edges
        return symmetric_csr(e.src, e.dst, e.length_m, self.graph.n_nodes)

    def profile_graph(self, profile: ActorProfile) -> ProfileGraph:
        """The graph filtered for ``profile`` (cached)."""
        if profile not in self._profiles:
            self._profiles[profile] = filter_for_profile(self.graph, self._edges, profile)
        return self._profiles[profile]

    def portal_tables(self, profile: ActorProfile) -> PortalTables | None:
        """The portal tables of ``profile``'s graph (built on first use, then cached; see
        :mod:`app.routing.portals` for their size and cost); None when they would exceed
        ``MAX_TABLES_BYTES`` (queries then search)."""
        if profile not in self._tables:
            pg = self.profile_graph(profile)
            self._tables[profile] = build_portal_tables(
                pg.csr, pg.row, self.graph.node_layer, max_bytes=MAX_TABLES_BYTES
            )
        return self._tables[profile]

    def has_tables(self, profile: ActorProfile) -> bool:
        """Whether a query of ``profile`` without closures is a table look-up now (its tables are built)."""
        return self._tables.get(profile) is not None

    def prepare(self, profiles: tuple[ActorProfile, ...]) -> None:
        """Build the filtered graphs and portal tables of ``profiles`` now (a server, before its first
        request), so no query pays for them."""
        for profile in profiles:
            self.portal_tables(profile)

    def _tables_for_query(self, profile: ActorProfile) -> PortalTables | None:
        """The tables once ``profile`` has been asked ``TABLES_AFTER_QUERIES`` times (None before: a one-shot
        query is cheaper searched than tabled)."""
        if profile not in self._tables:
            self._queries[profile] = self._queries.get(profile, 0) + 1
            if self._queries[profile] < TABLES_AFTER_QUERIES:
                return None
        return self.portal_tables(profile)

    def snap(
        self, xyz: np.ndarray, profile: ActorProfile, closed: np.ndarray | None = None
    ) -> tuple[int, bool]:
        """Nearest node where ``profile`` fits, on the walkable surface under the point ``xyz`` (3,).

        Returns the node index and whether the actor can stand at the point itself: its cell on the
        clearance raster of that node's layer is walkable with clearance >= width / 2 and headroom >=
        height. A node's clearance is the least over its footprint, so a point may stand where its own node
        is too tight; the route then still begins at the point and searches from the nearest usable node.

        Raises
        ------
        OutsideBuilding
            No walkable surface lies under the point (outside the building, in a wall or an obstacle).
        NoRoute
            The surface under the point has no space for the actor within ``SNAP_SEARCH_M``.
        """
        g = self.graph
        point = np.asarray(xyz, np.float64)
        if len(g.node_xyz) == 0:
            raise NoRoute(
                "the building has no walkable space: the navigation graph has no node "
                "(see the warnings in summary.json)"
            )
        node = self._nodes.node_under(
            point, SNAP_HORIZONTAL_TOLERANCE_M, SNAP_BELOW_SURFACE_M, SNAP_ABOVE_SURFACE_M
        )
        if node < 0:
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
        usable = self.profile_graph(profile).node_allowed
        if closed is not None:
            usable = usable & ~closed
        layer = int(g.node_layer[node])
        stands = self._sight.fits_at(layer, point, profile)
        if usable[node]:
            return node, stands
        distance = dijkstra(self._full_csr, indices=node, limit=SNAP_SEARCH_M)
        distance[~usable] = np.inf
        if not np.isfinite(distance).any():
            raise NoRoute(
                f"no space for a {profile.name} (width {profile.width_m} m, height "
                f"{profile.height_m} m) within {SNAP_SEARCH_M} m of ({point[0]:.2f}, {point[1]:.2f},"
                f" {point[2]:.2f})"
            )
        moved = int(np.argmin(distance))
        return moved, stands and int(g.node_layer[moved]) == layer

    def route(
        self,
        start_xyz: np.ndarray,
        targets_xyz: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...] = (),
        *,
        smooth: bool = True,
        deadline: float | None = None,
    ) -> Route:
        """Shortest route from ``start_xyz`` (3,) to the nearest of ``targets_xyz`` ((3,) or (t, 3)).

        ``smooth=False`` keeps every node centre of the graph path (for comparisons). ``deadline`` (a
        ``time.monotonic()`` value) is checked between the stages of the query.

        Raises
        ------
        OutsideBuilding
            A query point is outside the building or inside a wall.
        NoRoute
            No target can be reached by ``profile`` (the message says why), e.g. the start or every target
            lies in a closed area.
        InvalidConfig
            The closures would cost more than :data:`~app.routing.closures.CLOSURE_BUDGET` allows.
        RouteTooCostly
            The query ran past ``deadline``.
        """
        pg = self.profile_graph(profile)
        targets = np.atleast_2d(np.asarray(targets_xyz, np.float64))
        closed = self._closed(start_xyz, targets, profile, closures)
        _check_deadline(deadline)
        start, start_on = self.snap(start_xyz, profile, closed.nodes)
        snapped = self._snap_targets(targets, profile, closed.nodes, closed.targets)
        goals = np.array(
            sorted({n for n, _ in snapped if n >= 0 and pg.component[n] == pg.component[start]}), np.int64
        )
        if len(goals) == 0:
            raise NoRoute(self._reason(start, next(n for n, _ in snapped if n >= 0), profile))
        path = self._path(profile, start, goals, closed.nodes)
        _check_deadline(deadline)
        target_index = next(i for i, (n, _) in enumerate(snapped) if n == int(path[-1]))
        end_on = snapped[target_index][1]
        return self._shaper.shape(
            path,
            profile,
            closures,
            (start_xyz, start_on),
            (targets[target_index], end_on),
            target_index,
            smooth=smooth,
        )

    def _closed(
        self, start_xyz: np.ndarray, targets: np.ndarray, profile: ActorProfile, closures: tuple[Closure, ...]
    ) -> _Closed:
        """What ``closures`` shut for ``profile`` between ``start_xyz`` (3,) and ``targets`` (t, 3).

        Raises
        ------
        NoRoute
            The start, or every target, lies inside a closed area.
        InvalidConfig
            The closures would cost more than :data:`~app.routing.closures.CLOSURE_BUDGET` allows.
        """
        if not closures:
            return _Closed(nodes=None, targets=np.zeros(len(targets), bool))
        g = self.graph
        grow_m = float(g.node_size_m.max(initial=0.0)) / 2 + profile.radius_m
        work = closure_work(g.node_xyz, closures, grow_m=grow_m, height_m=profile.height_m)
        if work > CLOSURE_BUDGET.max_edge_tests:
            raise InvalidConfig(
                f"the closed polygons would cost {work} edge tests on this building (limit "
                f"{CLOSURE_BUDGET.max_edge_tests}): send fewer vertices or smaller polygons"
            )
        ends = closed_mask(
            np.vstack([np.asarray(start_xyz, np.float64)[None], targets]),
            np.zeros(len(targets) + 1),
            closures,
            radius_m=0.0,
            height_m=profile.height_m,
        )
        if ends[0]:
            raise NoRoute("the start lies inside a closed area: no route leaves it")
        if ends[1:].all():
            raise NoRoute(
                "the target lies inside a closed area"
                if len(targets) == 1
                else f"all {len(targets)} targets lie inside closed areas"
            )
        nodes = closed_mask(
            g.node_xyz,
            g.node_size_m.astype(np.float64) / 2,
            closures,
            radius_m=profile.radius_m,
            height_m=profile.height_m,
        )
        return _Closed(nodes=nodes, targets=ends[1:])

    def _path(
        self, profile: ActorProfile, start: int, goals: np.ndarray, closed: np.ndarray | None
    ) -> np.ndarray:
        """The shortest path of ``profile``'s graph from ``start`` to the nearest of ``goals``, avoiding the
        ``closed`` nodes: looked up in the portal tables, or searched where none serve (closed nodes change
        the distances, which is rare; a profile's first query; tables too large).

        Raises
        ------
        NoRoute
            The closed nodes block every path.
        """
        pg = self.profile_graph(profile)
        tables = None if closed is not None else self._tables_for_query(profile)
        if tables is None:
            found = pg.search.path(start, goals, blocked=closed)
            path = None if found is None else found[0]
        else:
            path = table_path(tables, pg.search, start, goals)
        if path is None:
            raise NoRoute(f"every path for a {profile.name} is blocked by the closed areas")
        return path

    def _snap_targets(
        self, targets: np.ndarray, profile: ActorProfile, closed: np.ndarray | None, skip: np.ndarray
    ) -> list[tuple[int, bool]]:
        """Snap every target; with several, one without space for the actor or in a closed area (``skip``)
        is left out (node -1)."""
        if len(targets) == 1:
            return [self.snap(targets[0], profile, closed)]
        snapped: list[tuple[int, bool]] = []
        for target, closed_target in zip(targets, skip, strict=True):
            if closed_target:
                snapped.append((-1, False))
                continue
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


@dataclass(frozen=True)
class _Closed:
    """What the closures of one query shut."""

    nodes: np.ndarray | None
    """(n,) bool, nodes the search leaves out (and so their edges); None without closures."""
    targets: np.ndarray
    """(t,) bool, targets inside a closed area."""


def _check_deadline(deadline: float | None) -> None:
    if deadline is not None and time.monotonic() > deadline:
        raise RouteTooCostly("the route query ran out of its time budget; simplify the closures or retry")


@functools.lru_cache(maxsize=8)
def _cached_router(path: str, _mtime_ns: int) -> Router:
    return Router(load_npz(Path(path)))


def load_router(graph_path: Path) -> Router:
    """The router of ``graph_path`` (``DIR/graph.npz``), cached per process until the file changes."""
    path = Path(graph_path).resolve()
    return _cached_router(str(path), path.stat().st_mtime_ns)

"""The shape of a route: its vertices from query point to query point, pulled taut, and what it walks on.

:class:`~app.routing.router.Router` finds the graph path; this module turns that node sequence into a
:class:`Route` (local frame): the query points join as ends where the body fits in a straight line, the
vertices are smoothed on the clearance rasters, and length, storeys, clearance, walking time and
turn-by-turn steps are measured along the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.graph.types import NODE_FLOOR, NODE_STAIR, NavGraph
from app.profiles import ActorProfile
from app.routing.closures import Closure
from app.routing.smoothing import Sight, drop_collinear, pull_string, tighten
from app.routing.steps import turn_by_turn

#: cells nearest a point where the body does not fit that are tried as the route's end
NEAREST_FIT_TRIES = 8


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
class RouteShaper:
    """Turns graph paths on ``graph`` into :class:`Route` s, smoothing with ``sight`` (its rasters)."""

    graph: NavGraph
    sight: Sight

    def with_query_points(
        self,
        nodes: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
        start: tuple[np.ndarray, bool],
        end: tuple[np.ndarray, bool],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Node centres of the path with the query points (or the nearest cells where the body fits to
        points it does not fit at) added as its ends.

        ``start`` and ``end`` are a query point (3,) and whether the actor stands at it. An end point joins
        the path when the body fits in a straight line from it to the end node's centre (no wall, step or
        closure between), so string pulling then starts from the point itself. A point the body does not
        fit at moves to the nearest such cell no farther than the node centre.
        Returns the (k,) node of each vertex (an end point takes its end node's) and the (k, 3) vertices.
        """
        g, sight = self.graph, self.sight
        xyz = g.node_xyz[nodes].copy()
        layers = g.node_layer[nodes[[0, -1]]].astype(np.int64)
        ends = []
        for index, (point, stands) in ((0, start), (-1, end)):
            reach_m = math.dist(np.asarray(point)[:2], xyz[index, :2])
            candidates = (
                np.asarray(point, np.float64)[None, :2]
                if stands
                else sight.nearest_fits(int(layers[index]), point, profile, reach_m)[:NEAREST_FIT_TRIES]
            )
            ends.append(sight.first_in_sight(int(layers[index]), candidates, xyz[index], profile, closures))
        start_at, end_at = ends
        head = [] if start_at is None else [start_at]
        tail = [] if end_at is None else [end_at]
        if len(head) + len(nodes) + len(tail) == 1:  # both ends on one node centre: still a line
            head = [xyz[0]]
        if head or tail:
            nodes = np.concatenate([nodes[:1]] * len(head) + [nodes] + [nodes[-1:]] * len(tail))
            xyz = np.vstack([*head, xyz, *tail])
        return nodes, xyz

    def shape(
        self,
        path: np.ndarray,
        profile: ActorProfile,
        closures: tuple[Closure, ...],
        start: tuple[np.ndarray, bool],
        end: tuple[np.ndarray, bool],
        target_index: int,
        *,
        smooth: bool = True,
    ) -> Route:
        """The :class:`Route` along the graph path ``path`` ((k,) node indices) from ``start`` to ``end``.

        ``start`` and ``end`` are a query point (3,) and whether the actor stands at it. With ``smooth`` the
        vertices are pulled taut on the clearance rasters (collinear runs merged, then string pulling), so
        the route runs straight where the body fits; the clearance reported is the least along its legs.
        """
        g, sight = self.graph, self.sight
        nodes, xyz = self.with_query_points(np.asarray(path, np.int64), profile, closures, start, end)
        layer = g.node_layer[nodes]
        if smooth:
            keep = drop_collinear(xyz, layer)
            # a merged leg runs through the node footprints it replaced: their least clearance bounds it
            legs = np.minimum.reduceat(g.node_clearance_m[nodes], keep)[:-1]
            legs = np.minimum(legs, g.node_clearance_m[nodes[keep[1:]]])
            xyz, nodes, layer = xyz[keep], nodes[keep], layer[keep]
            keep, segment_clearance = pull_string(sight, layer, xyz, legs, profile, closures)
            xyz, nodes, layer = xyz[keep], nodes[keep], layer[keep]
            segment_clearance = tighten(sight, layer, xyz, segment_clearance, profile, closures)
        else:
            clearance = g.node_clearance_m[nodes].astype(float)
            segment_clearance = list(np.minimum(clearance[:-1], clearance[1:]))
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

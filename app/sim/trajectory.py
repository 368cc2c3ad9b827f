"""The walk of a hand-held scanner through a scene: through every door, into every room, up every stair.

The walk lives on the surveyor's span graph of a :class:`~app.sim.walkgrid.WalkGrid` (5 cm unless one is
given): its largest connected part is what a surveyor can reach from the entrance. The surveyor is a
careful walker who turns sideways and ducks (:data:`SURVEYOR`), so a scan also covers what only a
narrow winding stair reaches; the routes octonav is judged on use the actor profiles. Waypoints
are both sides of every door, both ends of every flight (taken one right after the other, so the walk
passes the door and climbs the stair), and farthest-point samples every few metres of walkable area; they
are visited greedily, nearest first by walking distance, along shortest paths that keep away from walls
where they can. The path is smoothed a little and resampled at a fixed step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from app.errors import InvalidConfig
from app.profiles import ActorProfile
from app.sim.scene import Scene
from app.sim.walkgrid import ProfileGraph, WalkGrid, resample_polyline

#: grid of the walk when none is given: a 10 cm grid closes the tight winding stairs of houses (their
#: headroom and width are resolved a cell too short)
TRAJECTORY_CELL_M = 0.05
#: the scanner's operator: turned sideways (0.4 m), ducking under a low soffit (1.7 m), taking a tall
#: riser (0.25 m); walking speeds are set by :func:`walking_trajectory`
SURVEYOR = ActorProfile("surveyor", 0.40, 1.70, 0.25, True, 1.0, 0.5)
#: walkable area covered by one farthest-point waypoint: one every WAYPOINT_SPACING_M
WAYPOINT_SPACING_M = 3.0
#: farthest-point sampling runs over at most this many spans (drawn at random) to bound its cost
WAYPOINT_CANDIDATES = 8_000
#: vertical distances count this much more than horizontal ones when spreading waypoints, so one storey's
#: waypoint never stands for the floor above it
STOREY_Z_WEIGHT = 3.0
#: a surveyor keeps this far from walls where the building allows
COMFORT_CLEARANCE_M = 0.4
#: cost factor of stepping onto a span closer to a wall than COMFORT_CLEARANCE_M
NARROW_COST_FACTOR = 3.0
#: how far from a door's centre its two waypoints lie, along its normal
DOOR_WAYPOINT_OFFSET_M = 0.6
#: first search radius (cost metres) for the next waypoint; widened when nothing is in reach
SEARCH_LIMIT_M = 12.0
#: nodes of the moving average that smooths the grid path's zig-zag
SMOOTHING_NODES = 5
SPEED_RANGE_MPS = (0.6, 1.4)


@dataclass(frozen=True)
class Trajectory:
    """Scanner head positions (n, 3) world metres and their times (n,) seconds from the start of the walk."""

    positions: np.ndarray
    time_s: np.ndarray


@dataclass(frozen=True)
class _Waypoints:
    """Spans to visit; ``partner[i]`` (index into ``spans``, -1 none) must be visited right after ``i``."""

    spans: np.ndarray
    partner: np.ndarray


def walking_trajectory(scene: Scene, *, rng: np.random.Generator, grid: WalkGrid | None = None,
                       head_height_m: float = 1.6, speed_mps: float = 1.0, step_m: float = 0.1) -> Trajectory:
    """Walk through every reachable room and up every stair of ``scene``, carrying the scanner at head height.

    Parameters
    ----------
    scene : Scene
    rng : numpy.random.Generator
        Chooses the start and the waypoint candidates; the same seed gives the same walk.
    grid : WalkGrid, optional
        A grid of the scene to walk on; by default one with :data:`TRAJECTORY_CELL_M` cells is built.
    head_height_m : float
        Scanner height above the walking surface.
    speed_mps : float
        Walking speed along the path, within :data:`SPEED_RANGE_MPS`.
    step_m : float
        Spacing of the returned positions along the path.

    Returns
    -------
    Trajectory
        Positions (n, 3) float64 and times (n,) float64 (``time_s[0] == 0``).

    Raises
    ------
    InvalidConfig
        A speed, height or step out of range, or a scene with no surface the surveyor can stand on.
    """
    low, high = SPEED_RANGE_MPS
    if not low <= speed_mps <= high:
        raise InvalidConfig(f"walking speed must be within {low} .. {high} m/s, got {speed_mps}")
    if not 0.3 <= head_height_m <= 2.5:
        raise InvalidConfig(f"scanner head height must be within 0.3 .. 2.5 m, got {head_height_m}")
    if not step_m > 0:
        raise InvalidConfig(f"trajectory step must be positive, got {step_m}")
    grid = grid if grid is not None else WalkGrid.build(scene, cell_m=TRAJECTORY_CELL_M)
    walker = grid.profile_graph(SURVEYOR)
    if not walker.fits.any():
        raise InvalidConfig(f"scene {scene.name or '(unnamed)'!r} has no walkable surface a surveyor fits on "
                            f"(no floor, ramp or stair marked walkable): there is nowhere to walk")
    member = _largest_component(grid, walker)
    start = _start_span(grid, walker, member, rng)
    waypoints = _waypoints(scene, grid, walker, member, start, rng)
    nodes = _tour(_walking_cost(walker), start, waypoints)
    path = grid.span_xyz(nodes)
    positions = resample_polyline(_smooth(path, SMOOTHING_NODES), step_m)
    positions[:, 2] += head_height_m
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))]
    return Trajectory(positions, arc / speed_mps)


def _largest_component(grid: WalkGrid, pg: ProfileGraph) -> np.ndarray:
    """(S,) bool: fitting spans of the connected part of the graph with the most indoor area.

    Indoor spans have something above them (finite headroom): a surveyor scans the inside of a building,
    not the top of an unroofed slab, however large.
    """
    _, label = csgraph.connected_components(pg.graph, directed=False)
    indoor = pg.fits & np.isfinite(grid.span_top_m)
    size = np.bincount(label[indoor if indoor.any() else pg.fits], minlength=int(label.max()) + 1)
    return pg.fits & (label == np.argmax(size))


def _start_span(grid: WalkGrid, pg: ProfileGraph, member: np.ndarray, rng: np.random.Generator) -> int:
    """A random span of the lowest level of the walk, away from walls if possible."""
    z = grid.span_z_m
    lowest = member & (z <= z[member].min() + 0.5)
    roomy = lowest & (pg.clearance_m >= COMFORT_CLEARANCE_M)
    candidates = np.flatnonzero(roomy if roomy.any() else lowest)
    return int(rng.choice(candidates))


def _waypoints(scene: Scene, grid: WalkGrid, pg: ProfileGraph, member: np.ndarray, start: int,
               rng: np.random.Generator) -> _Waypoints:
    """Door sides and flight ends in pairs, then farthest-point samples over the rest of the walk."""
    ends = []
    for flight in scene.flights:
        ends.append((flight.bottom_xyz, flight.top_xyz))
    for door in scene.doors:
        across = np.r_[door.normal_xy, 0.0] * DOOR_WAYPOINT_OFFSET_M
        ends.append((door.centre_xyz - across, door.centre_xyz + across))
    spans, partner = [], []
    if ends:
        points = np.asarray(ends, np.float64).reshape(-1, 3)
        snapped = grid.spans_near(points, horizontal_m=1.0, vertical_m=0.5, mask=member).reshape(-1, 2)
        for a, b in snapped[(snapped >= 0).all(axis=1)]:  # a pair with an end off the walk is skipped
            spans += [a, b]
            partner += [len(spans) - 1, len(spans) - 2]
    seeds = np.array([start, *spans], np.int64)

    # waypoints where a surveyor would stand: off the walls, unless the walk is all narrow
    roomy = member & (pg.clearance_m >= COMFORT_CLEARANCE_M)
    candidates = np.flatnonzero(roomy if roomy.any() else member)
    if len(candidates) > WAYPOINT_CANDIDATES:
        candidates = np.sort(rng.choice(candidates, WAYPOINT_CANDIDATES, replace=False))
    scale = np.array([1.0, 1.0, STOREY_Z_WEIGHT])
    where = grid.span_xyz(candidates) * scale
    seed_xyz = grid.span_xyz(seeds) * scale
    nearest = np.full(len(candidates), np.inf)
    for chunk in np.array_split(seed_xyz, max(1, len(seeds) // 64)):  # bounded memory
        nearest = np.minimum(nearest, np.linalg.norm(where[:, None] - chunk[None], axis=2).min(axis=1))
    sampled = []
    while len(candidates) and nearest.max() > WAYPOINT_SPACING_M:
        pick = int(np.argmax(nearest))
        sampled.append(candidates[pick])
        nearest = np.minimum(nearest, np.linalg.norm(where - where[pick], axis=1))
    return _Waypoints(np.array(spans + sampled, np.int64),
                      np.array(partner + [-1] * len(sampled), np.int64))


def _walking_cost(pg: ProfileGraph) -> sp.csr_array:
    """The surveyor's graph with steps onto narrow spans made dearer, so the walk keeps off the walls."""
    graph = pg.graph.tocsr(copy=True)
    narrow = pg.clearance_m < COMFORT_CLEARANCE_M
    graph.data = graph.data * np.where(narrow[graph.indices], NARROW_COST_FACTOR, 1.0)
    return graph


def _tour(cost: sp.csr_array, start: int, waypoints: _Waypoints) -> np.ndarray:
    """Span sequence visiting every waypoint greedily (nearest first, partners right after).

    One multi-source search splits the walk into the geodesic Voronoi regions of the waypoints; regions that
    touch give a small graph of waypoints whose edges are the shortest paths through the touching point.
    The greedy tour runs on that graph, so it costs one search of the span graph instead of one per leg.
    """
    spans = np.unique(np.r_[start, waypoints.spans])
    n = len(spans)
    partner_of = np.full(n, -1, np.int64)
    paired = waypoints.partner >= 0
    partner_of[np.searchsorted(spans, waypoints.spans[paired])] = np.searchsorted(
        spans, waypoints.spans[waypoints.partner[paired]])
    dist, pred, source = csgraph.dijkstra(cost, indices=spans, min_only=True, return_predecessors=True)
    owner = np.where(source >= 0, np.searchsorted(spans, np.maximum(source, 0)), -1)
    edges = cost.tocoo()
    u, v, w = edges.row.astype(np.int64), edges.col.astype(np.int64), edges.data
    crossing = (owner[u] >= 0) & (owner[v] >= 0) & (owner[u] != owner[v])
    u, v, w = u[crossing], v[crossing], w[crossing]
    a, b, total = owner[u], owner[v], dist[u] + w + dist[v]
    order = np.lexsort((total, b, a))
    first = np.r_[True, (a[order][1:] != a[order][:-1]) | (b[order][1:] != b[order][:-1])] if len(order) \
        else np.zeros(0, bool)
    best = order[first]  # the cheapest step from each region into each neighbouring one
    hops = sp.csr_array((total[best], (a[best], b[best])), shape=(n, n))
    through = {(int(x), int(y)): (int(p), int(q)) for x, y, p, q in zip(a[best], b[best], u[best], v[best],
                                                                         strict=True)}

    def leg(x: int, y: int) -> np.ndarray:
        p, q = through[(x, y)]
        return np.r_[_path(pred, int(spans[x]), p), _path(pred, int(spans[y]), q)[::-1]]

    current = int(np.searchsorted(spans, start))
    visited = np.zeros(n, bool)
    visited[current] = True
    legs = [np.array([start], np.int64)]
    forced = -1
    while not visited.all():
        reach, hop_pred = csgraph.dijkstra(hops, indices=current, return_predecessors=True)
        reach[visited] = np.inf
        if forced >= 0 and np.isfinite(reach[forced]):
            target = forced
        elif np.isfinite(reach).any():
            target = int(np.argmin(reach))
        else:
            break  # the rest lies off the walk's component
        chain = _path(hop_pred, current, target)
        legs += [leg(int(x), int(y))[1:] for x, y in zip(chain[:-1], chain[1:], strict=True)]
        visited[chain] = True
        current = target
        partner = int(partner_of[target])
        forced = partner if partner >= 0 and not visited[partner] else -1
    return np.concatenate(legs)


def _path(pred: np.ndarray, start: int, goal: int) -> np.ndarray:
    """Nodes from ``start`` to ``goal`` along a Dijkstra predecessor array."""
    path = [goal]
    while path[-1] != start:
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], np.int64)


def _smooth(path: np.ndarray, window: int) -> np.ndarray:
    """Moving average of a (k, 3) path over ``window`` nodes, ends kept in place."""
    if len(path) <= window:
        return path
    half = window // 2
    padded = np.concatenate([np.repeat(path[:1], half, 0), path, np.repeat(path[-1:], half, 0)])
    kernel = np.ones(window) / window
    smooth = np.column_stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(3)])
    smooth[[0, -1]] = path[[0, -1]]
    return smooth

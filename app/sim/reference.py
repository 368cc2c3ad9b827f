"""Reference route pairs for the benchmark: start and goal points with their true shortest length.

Points are drawn uniformly over the surfaces a person fits on and can reach (the largest connected part of
the person's span graph), so every pair has a person's route and some are out of reach of the wider
firefighter or of the wheelchair — which is what the benchmark has to see octonav get right. Half the pairs
join two rooms of one storey (rooms are the parts of a storey that its doorways separate), half join two
storeys. Every pair is planned for every profile on the true geometry (:class:`~app.sim.walkgrid.WalkGrid`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from app.errors import InvalidConfig
from app.profiles import ActorProfile, load_profile
from app.sim.scene import DoorTruth, Scene
from app.sim.walkgrid import ProfileGraph, WalkGrid, resample_polyline

#: half depth of a doorway across its wall: spans this close to the door's plane belong to the opening
DOOR_HALF_DEPTH_M = 0.35
#: parts of a storey smaller than this (slivers left by cutting doorways) are not rooms
MIN_ROOM_AREA_M2 = 1.0


@dataclass(frozen=True)
class ReferencePair:
    """One start–goal pair for one profile, with the reference result.

    ``start_xyz`` / ``goal_xyz`` (3,) world metres on the walking surface; ``length_m`` the reference
    route's length (inf when not ``reachable``); ``same_storey`` both ends on one storey; ``through_door``
    one storey and the reference path passes a doorway of :attr:`Scene.doors`.
    """

    start_xyz: np.ndarray
    goal_xyz: np.ndarray
    profile: str
    reachable: bool
    length_m: float
    same_storey: bool
    through_door: bool


def reference_pairs(scene: Scene, grid: WalkGrid, *, n_pairs: int, rng: np.random.Generator,
                    profiles: tuple[str | ActorProfile, ...] = ("person", "firefighter", "wheelchair"),
                    ) -> tuple[ReferencePair, ...]:
    """Draw ``n_pairs`` start–goal pairs and plan each for every profile.

    Parameters
    ----------
    scene : Scene
        The scene ``grid`` was built from (its doors define the rooms).
    grid : WalkGrid
    n_pairs : int
        Point pairs to draw: ``n_pairs // 2`` across storeys (none when there is one storey), the rest on one
        storey between two rooms (any two points of the storey when doorways separate no rooms).
    rng : numpy.random.Generator
    profiles : tuple of str or ActorProfile

    Returns
    -------
    tuple of ReferencePair
        ``n_pairs * len(profiles)`` pairs, pair by pair, profiles in the given order.

    Raises
    ------
    InvalidConfig
        No surface of the scene takes a person.
    """
    person = grid.profile_graph("person")
    if not person.fits.any():
        raise InvalidConfig(f"scene {scene.name or '(unnamed)'!r} has no surface a person fits on: "
                            f"no reference routes can be drawn")
    # the largest connected part for a person: islands (a room behind a shut door, a patch walled in by
    # furniture) would make pairs nobody can walk
    _, part = csgraph.connected_components(person.graph, directed=False)
    main = person.fits & (part == np.argmax(np.bincount(part[person.fits])))
    storey = np.where(main, scene.face_storey[grid.span_face].astype(np.int64), -1)
    room = _rooms(grid, person, storey, scene.doors)
    storeys = np.unique(storey[storey >= 0])
    n_cross = n_pairs // 2 if len(storeys) > 1 else 0
    ends = [*_same_storey_ends(storey, room, n_pairs - n_cross, rng),
            *_cross_storey_ends(storey, n_cross, rng)]
    bodies = [p if isinstance(p, ActorProfile) else load_profile(p) for p in profiles]
    out = []
    for start, goal in ends:
        start_xyz, goal_xyz = grid.span_xyz(np.array([start, goal]))
        same = bool(storey[start] == storey[goal])
        for body in bodies:
            route = grid.route(start_xyz, goal_xyz, body)
            door = same and route.reachable and _passes_door(route.polyline, scene.doors, grid.cell_m)
            out.append(ReferencePair(start_xyz, goal_xyz, body.name, route.reachable, route.length_m, same,
                                     door))
    return tuple(out)


def _in_doorway(xyz: np.ndarray, door: DoorTruth, *, margin_m: float) -> np.ndarray:
    """(n,) bool: points (n, 3) inside a door's opening, widened by ``margin_m`` along the wall."""
    normal = np.asarray(door.normal_xy, np.float64)
    along = np.array([-normal[1], normal[0]])
    offset = xyz[:, :2] - door.centre_xyz[:2]
    dz = xyz[:, 2] - door.centre_xyz[2]
    return ((np.abs(offset @ along) <= door.width_m / 2 + margin_m)
            & (np.abs(offset @ normal) <= DOOR_HALF_DEPTH_M) & (dz > -0.5) & (dz < door.height_m))


def _rooms(grid: WalkGrid, pg: ProfileGraph, storey: np.ndarray, doors: tuple[DoorTruth, ...]) -> np.ndarray:
    """(S,) int64 room label of each span (-1: no room): the parts of each storey its doorways separate."""
    keep = storey >= 0
    for door in doors:
        # only the spans in the columns round the opening can be in it
        reach = door.width_m / 2 + grid.cell_m + DOOR_HALF_DEPTH_M
        lo, hi = door.centre_xyz[:2] - reach, door.centre_xyz[:2] + reach
        ij = np.stack(np.meshgrid(np.arange(lo[0], hi[0] + grid.cell_m, grid.cell_m),
                                  np.arange(lo[1], hi[1] + grid.cell_m, grid.cell_m)), -1).reshape(-1, 2)
        columns = np.unique(grid.column_of(ij))
        _, spans = grid.spans_of_columns(columns[columns >= 0])
        keep[spans[_in_doorway(grid.span_xyz(spans), door, margin_m=grid.cell_m)]] = False
    edges = pg.graph.tocoo()
    a, b = edges.row, edges.col
    inside = keep[a] & keep[b] & (storey[a] == storey[b])
    n = grid.n_spans
    _, label = csgraph.connected_components(sp.csr_array((np.ones(int(inside.sum())), (a[inside], b[inside])),
                                                         shape=(n, n)), directed=False)
    size = np.bincount(label, weights=keep.astype(float)) * grid.cell_m ** 2
    return np.where(keep & (size[label] >= MIN_ROOM_AREA_M2), label, -1)


def _same_storey_ends(storey: np.ndarray, room: np.ndarray, n: int, rng: np.random.Generator
                      ) -> list[tuple[int, int]]:
    """Start uniform over the rooms of storeys with two or more; goal uniform over another room of it."""
    multi = [int(s) for s in np.unique(storey[storey >= 0])
             if len(np.unique(room[(storey == s) & (room >= 0)])) > 1]
    ends = []
    if multi:
        start_pool = np.flatnonzero(np.isin(storey, multi) & (room >= 0))
        for start in rng.choice(start_pool, n):
            goal_pool = np.flatnonzero((storey == storey[start]) & (room >= 0) & (room != room[start]))
            ends.append((int(start), int(rng.choice(goal_pool))))
    else:  # doorways separate nothing: any two points of one storey
        pool = np.flatnonzero(storey >= 0)
        for start in rng.choice(pool, n):
            ends.append((int(start), int(rng.choice(np.flatnonzero(storey == storey[start])))))
    return ends


def _cross_storey_ends(storey: np.ndarray, n: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """Start uniform over every storey, goal uniform over the other storeys."""
    pool = np.flatnonzero(storey >= 0)
    ends = []
    for start in rng.choice(pool, n) if n else ():
        ends.append((int(start), int(rng.choice(np.flatnonzero((storey >= 0) & (storey != storey[start]))))))
    return ends


def _passes_door(polyline: np.ndarray, doors: tuple[DoorTruth, ...], cell_m: float) -> bool:
    """Whether a route (k, 3) crosses the opening of one of ``doors``."""
    samples = resample_polyline(polyline, cell_m)
    return any(_in_doorway(samples, door, margin_m=0.0).any() for door in doors)

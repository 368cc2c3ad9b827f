"""Random building plans: every family drawn, built and checked against its own truth."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass

import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("embreex")
pytest.importorskip("shapely")


import scipy.sparse as sp  # noqa: E402
from scipy.sparse import csgraph  # noqa: E402
from shapely.geometry import MultiPoint, Point, Polygon  # noqa: E402

from app.errors import InvalidConfig  # noqa: E402
from app.sim.plans import PlanSpec, build_scene, draw_plan, random_scene  # noqa: E402
from app.sim.plans.parts import LEAF_M, LEAF_OPEN_DEG, Door, leaf_corners  # noqa: E402
from app.sim.raycast import RayCaster  # noqa: E402
from app.sim.scene import (  # noqa: E402
    CEILING,
    FAMILIES,
    FLOOR,
    OBSTACLE,
    STAIR,
    STAIR_TYPES,
    WALL,
    rotate_z,
)
from app.sim.walkgrid import SNAP_HORIZONTAL_M, SNAP_VERTICAL_M, WalkGrid  # noqa: E402


def _seed(family: str, k: int = 0) -> int:
    """A seed whose drawn family is ``family`` (the family cycles with seed % 8)."""
    return FAMILIES.index(family) + len(FAMILIES) * k


def _local(scene, xyz: np.ndarray) -> np.ndarray:
    """World points back into the building's own frame (undo offset, then rotation)."""
    plan = scene.metadata["plan"]
    return rotate_z(np.asarray(xyz, float) - np.asarray(plan["offset_m"]), -plan["rotation_deg"])


@pytest.fixture(scope="module")
def scenes() -> dict:
    """One building of every family (built once for the module)."""
    return {family: random_scene(_seed(family, 2)) for family in FAMILIES}


def _connected(n: int, edges: list[tuple[int, int]]) -> bool:
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        parent[find(a)] = find(b)
    return len({find(i) for i in range(n)}) == 1


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_builds_with_consistent_truth(scenes, family):
    scene = scenes[family]
    seed = _seed(family, 2)
    assert scene.family == family and scene.name == f"random-{seed}"
    assert scene.metadata["seed"] == seed and scene.metadata["plan"] == asdict(draw_plan(seed))
    json.dumps(scene.metadata)  # JSON-able as it stands
    assert 0 < len(scene.faces) < 200_000
    assert [s.index for s in scene.storeys] == list(range(len(scene.storeys)))
    assert np.all(np.diff([s.floor_z_m for s in scene.storeys]) > 0)
    assert all(s.ceiling_z_m - s.floor_z_m >= 2.1 for s in scene.storeys)
    # every level reachable from every other by its flights
    assert _connected(len(scene.storeys), [(f.bottom_storey, f.top_storey) for f in scene.flights])
    for f in scene.flights:
        assert f.top_storey != f.bottom_storey
        assert f.z_bottom_m == pytest.approx(scene.storeys[f.bottom_storey].floor_z_m)
        assert f.z_top_m == pytest.approx(scene.storeys[f.top_storey].floor_z_m)
    floor = (scene.face_class == FLOOR) & scene.face_walkable & (scene.face_flight < 0)  # ramps slope
    assert set(np.unique(scene.face_storey[floor])) <= set(range(len(scene.storeys)))
    # a floor face lies at its storey's floor height (thresholds up to 2 cm above it)
    z = scene.triangles[floor][:, :, 2].mean(axis=1)
    floor_z = np.array([s.floor_z_m for s in scene.storeys])[scene.face_storey[floor]]
    assert np.all((z >= floor_z - 1e-6) & (z <= floor_z + 0.021))
    partial_levels = {s.index for s in scene.storeys if s.partial}
    assert set(np.unique(scene.face_storey[scene.face_partial])) <= partial_levels
    assert {FLOOR, CEILING, WALL, STAIR, OBSTACLE} <= set(np.unique(scene.face_class))
    # the world frame is turned and far from the origin, never axis-aligned by construction
    assert np.abs(scene.vertices[:, :2]).max() > 10 or scene.metadata["plan"]["offset_m"][0] == 0


def test_plans_are_deterministic_and_differ_between_seeds():
    a, b, c = random_scene(21), random_scene(21), random_scene(29)
    assert draw_plan(21) == draw_plan(21) and draw_plan(21) != draw_plan(29)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.face_class, b.face_class)
    same_shape = a.vertices.shape == c.vertices.shape
    assert a.family == c.family and not (same_shape and np.allclose(a.vertices, c.vertices))
    assert isinstance(draw_plan(21), PlanSpec)
    assert build_scene(draw_plan(21)).vertices.shape == a.vertices.shape


def test_unknown_family_is_refused():
    with pytest.raises(InvalidConfig):
        draw_plan(0, family="castle")


def test_family_may_be_forced():
    scene = random_scene(3, family="corridor")
    assert scene.family == "corridor" and scene.name == "random-3"


def test_doors_are_in_range_and_one_in_ten_is_shut(scenes):
    for scene in scenes.values():
        if not scene.doors:
            continue
        width = np.array([d.width_m for d in scene.doors])
        height = np.array([d.height_m for d in scene.doors])
        assert np.all((width >= 0.7) & (width <= 1.2)), scene.family
        assert np.all((height >= 2.0) & (height <= 2.4)), scene.family
        assert sum(d.leaf == "shut" for d in scene.doors) >= len(scene.doors) / 10
        assert {d.leaf for d in scene.doors} <= {"none", "open", "shut"}
        for d in scene.doors:
            assert np.linalg.norm(d.normal_xy) == pytest.approx(1.0)
            assert d.centre_xyz[2] == pytest.approx(scene.storeys[d.storey].floor_z_m)


def test_mezzanine_is_a_partial_storey_on_20_to_70_percent():
    for k in range(3):
        scene = random_scene(_seed("mezzanine_hall", k))
        mezz = [s for s in scene.storeys if s.name == "mezzanine"]
        assert len(mezz) == 1 and mezz[0].partial
        footprint = Polygon(mezz[0].footprint_xy)
        hall = scene.storeys[0]
        layout = scene.metadata["layout"]
        share = footprint.area / (layout["length_m"] * layout["depth_m"])
        assert 0.2 <= share <= 0.7
        assert hall.floor_z_m < mezz[0].floor_z_m < hall.ceiling_z_m
        sel = (scene.face_storey == mezz[0].index) & (scene.face_class == FLOOR)
        centres = scene.triangles[sel].mean(axis=1)
        assert len(centres) and all(footprint.buffer(0.01).contains(Point(c[:2])) for c in centres)
        assert np.all(scene.face_partial[sel])
        assert any(f.top_storey == mezz[0].index for f in scene.flights)


def test_atrium_is_open_from_the_top_storey_to_the_ground_floor():
    for k in range(2):
        scene = random_scene(_seed("atrium", k))
        x0, y0, x1, y1 = scene.metadata["layout"]["atrium_xy"]
        plan = scene.metadata["plan"]
        top = scene.storeys[-1]
        start = rotate_z(np.array([[(x0 + x1) / 2, (y0 + y1) / 2, 0.0]]), plan["rotation_deg"])
        start = start + np.array([plan["offset_m"][0], plan["offset_m"][1], top.floor_z_m + 0.5])
        hits = RayCaster(scene).first_hits(start, np.array([[0.0, 0.0, -1.0]]))
        face = int(hits.face[0])
        assert face >= 0 and scene.face_class[face] == FLOOR and scene.face_storey[face] == 0
        assert len(scene.storeys) >= 2


def test_shaped_envelopes_are_not_convex():
    shapes = set()
    for k in range(3):  # the shape cycles with seed // 48
        seed = _seed("shaped_envelope", 6 * k)
        scene = random_scene(seed)
        shapes.add(scene.metadata["plan"]["params"]["shape"])
        ground = (scene.face_storey == 0) & (scene.face_class == FLOOR) & scene.face_walkable
        tri = scene.triangles[ground][:, :, :2]
        area = scene.face_areas()[ground].sum()
        hull = MultiPoint(tri.reshape(-1, 2)).convex_hull.area
        assert area < 0.9 * hull
    assert shapes == {"L", "T", "U"}


def test_angled_wing_has_walls_off_the_main_axes():
    for k in range(2):
        scene = random_scene(_seed("angled_wing", k))
        plan = scene.metadata["plan"]
        wing = plan["params"]["wing_deg"]
        assert 15 <= abs(wing) <= 75
        walls = scene.face_class == WALL
        n = scene.face_normals()[walls]
        n = n[np.abs(n[:, 2]) < 1e-6]
        heading = (np.degrees(np.arctan2(n[:, 1], n[:, 0])) - plan["rotation_deg"]) % 90
        # the wing's own walls, and the arc of the curved façade, stand at angles off the main axes
        assert np.sum(np.abs(heading - wing % 90) < 0.5) >= 8
        off_axis = (heading > 1) & (heading < 89)
        assert len(np.unique(np.round(heading[off_axis]))) >= 6


def test_split_levels_step_by_half_a_storey_with_short_stairs():
    for k in range(2):
        scene = random_scene(_seed("split_level", k))
        half = scene.metadata["layout"]["half_storey_m"]
        z = np.array([s.floor_z_m for s in scene.storeys])
        assert len(z) >= 2 and np.allclose(np.diff(z), half)
        assert all(3 <= f.n_risers <= 9 for f in scene.flights)
        assert all(s.partial for s in scene.storeys)


def test_basement_and_hall_clear_heights():
    scene = random_scene(_seed("basement_hall", 0))  # the basement-and-hall variant
    names = {s.name: s for s in scene.storeys}
    basement, hall = names["basement"], names["hall"]
    assert basement.index == 0 and hall.index == 1
    assert basement.ceiling_z_m - basement.floor_z_m == pytest.approx(2.3, abs=0.05)
    assert hall.ceiling_z_m - hall.floor_z_m == pytest.approx(6.0, abs=0.1)


def test_seed_list_covers_every_family_and_stair_type():
    seeds = range(240)
    pairs = {(p.family, p.stair_type) for p in map(draw_plan, seeds)}
    assert {f for f, _ in pairs} == set(FAMILIES)
    assert len(pairs) >= 0.8 * len(FAMILIES) * (len(STAIR_TYPES) - 1)
    assert any(draw_plan(s).ramp for s in seeds)


def test_built_flights_cover_every_stair_type():
    seen = set()
    for k in range(6):  # corridor buildings cycle through the main stair types
        seen |= {f.stair_type for f in random_scene(_seed("corridor", k)).flights}
    ramp_seed = next(s for s in range(200) if draw_plan(s).ramp)
    flights = random_scene(ramp_seed).flights
    seen |= {f.stair_type for f in flights}
    assert seen == set(STAIR_TYPES)
    ramp = [f for f in flights if f.stair_type == "ramp"]
    assert ramp and 1 / 20 <= draw_plan(ramp_seed).ramp_slope <= 1 / 12
    assert all(0.3 <= f.z_top_m - f.z_bottom_m <= 0.45 for f in ramp)


def _room_points(scene, rng: np.random.Generator) -> np.ndarray:
    """Points 1.2 m above random floor faces of every storey, and 0.6 m either side of every doorway."""
    floor = np.flatnonzero((scene.face_class == FLOOR) & scene.face_walkable)
    pick = rng.choice(floor, min(len(floor), 6 * len(scene.storeys)), replace=False)
    pts = [scene.triangles[pick].mean(axis=1) + [0, 0, 1.2]]
    for d in scene.doors:
        n = np.r_[d.normal_xy, 0.0]
        pts.append(np.stack([d.centre_xyz + 0.6 * n, d.centre_xyz - 0.6 * n]) + [0, 0, 1.2])
    return np.concatenate(pts)


def test_the_shell_is_closed_from_inside(scenes):
    rng = np.random.default_rng(7)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for scene in scenes.values():
        points = _room_points(scene, rng)
        origins = np.repeat(points, len(d), axis=0)
        directions = np.tile(d, (len(points), 1))
        hits = RayCaster(scene).first_hits(origins, directions, max_range_m=100.0)
        missed = ~np.isfinite(hits.distance_m)
        leaking = points[np.unique(np.flatnonzero(missed) // len(d))]
        assert not missed.any(), (scene.family, int(missed.sum()), leaking[:3])


def test_random_scene_is_fast():
    for family in ("shaped_envelope", "basement_hall"):
        seconds = []
        for _ in range(2):  # the better of two runs, so a busy machine does not decide
            t0 = time.perf_counter()
            random_scene(_seed(family, 5))
            seconds.append(time.perf_counter() - t0)
        assert min(seconds) < 2.0


# -- walkable as designed: the reference planner on the true mesh ----------------------------------------

#: the body the buildings are checked for, and the walk grid's cell (coarse enough to stay quick)
WALKER = "person"
WALK_CELL_M = 0.1
#: a doorway is crossed from this far in front of it to this far behind it, in less than DOOR_ROUTE_M
DOOR_APPROACH_M = 0.6
DOOR_ROUTE_M = 2.0
#: share of the walkable area that must be one connected piece (doors that are shut taken as open)
CONNECTED_SHARE = 0.95


@dataclass(frozen=True)
class Walkability:
    """How a person gets about a random building, measured by the reference planner.

    ``n_doors`` counts the doorways whose leaf is not shut, ``blocked_doors`` are indices into
    ``scene.doors`` of those a person cannot cross within :data:`DOOR_ROUTE_M`; ``broken_flights``
    indices of flights whose two standing points are not joined; ``connected_share`` the share of the area
    where the person fits that lies in the largest connected piece, each shut doorway counted as passable.
    """

    seed: int
    family: str
    n_doors: int
    blocked_doors: tuple[int, ...]
    broken_flights: tuple[int, ...]
    connected_share: float


def walkability(seed: int, *, cell_m: float = WALK_CELL_M) -> Walkability:
    """Build ``random_scene(seed)`` and its :class:`WalkGrid`; check doorways, flights and connectivity."""
    scene = random_scene(seed)
    grid = WalkGrid.build(scene, cell_m=cell_m)
    pg = grid.profile_graph(WALKER)
    normal = np.array([np.r_[d.normal_xy, 0.0] for d in scene.doors]).reshape(-1, 3)
    centre = np.array([d.centre_xyz for d in scene.doors]).reshape(-1, 3)
    ends = np.stack([centre + DOOR_APPROACH_M * normal, centre - DOOR_APPROACH_M * normal], axis=1)
    snapped = grid.spans_near(ends.reshape(-1, 3), horizontal_m=SNAP_HORIZONTAL_M, vertical_m=SNAP_VERTICAL_M,
                              mask=pg.fits).reshape(-1, 2)
    shut = np.array([d.leaf == "shut" for d in scene.doors], bool)
    # a shut doorway joins the floor either side of it, as if it stood open
    pairs = snapped[shut & (snapped >= 0).all(axis=1)]
    bridge = sp.csr_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=pg.graph.shape)
    _, piece = csgraph.connected_components(pg.graph + bridge + bridge.T, directed=False)
    fits = np.flatnonzero(pg.fits)
    share = float(np.bincount(piece[fits]).max() / len(fits)) if len(fits) else 0.0

    # the grid path bounds the taut route from above: only doorways it does not clear need a real route
    open_doors = np.flatnonzero(~shut)
    known = open_doors[(snapped[open_doors] >= 0).all(axis=1)]
    cleared = set()
    for lo in range(0, len(known), 8):  # a few sources at a time: each returns a row over every span
        chunk = known[lo:lo + 8]
        dist = csgraph.dijkstra(pg.graph, indices=snapped[chunk, 0], limit=DOOR_ROUTE_M)
        cleared |= set(chunk[dist[np.arange(len(chunk)), snapped[chunk, 1]] < DOOR_ROUTE_M].tolist())
    blocked = []
    for i in open_doors:
        if i in cleared:
            continue
        route = grid.route(ends[i, 0], ends[i, 1], WALKER)
        if not (route.reachable and route.length_m < DOOR_ROUTE_M):
            blocked.append(int(i))
    _, walked = csgraph.connected_components(pg.graph, directed=False)
    broken = []
    for f in scene.flights:
        bottom, top = grid.spans_near(np.stack([f.bottom_xyz, f.top_xyz]), horizontal_m=SNAP_HORIZONTAL_M,
                                      vertical_m=SNAP_VERTICAL_M, mask=pg.fits)
        if bottom < 0 or top < 0 or walked[bottom] != walked[top]:
            broken.append(f.index)
    return Walkability(seed, scene.family, int((~shut).sum()), tuple(blocked), tuple(broken), share)


#: one building of every family (seeds 0-7), then every family again with the next main stair type
WALK_SEEDS = (*range(8), 9, 11, 12, 14)


def test_random_buildings_are_walkable_as_designed():
    """Every doorway not shut lets a person through, every flight joins its levels, the floor is one piece."""
    results = [walkability(seed) for seed in WALK_SEEDS]
    for r in results:
        assert r.n_doors == 0 or not r.blocked_doors, r
        assert not r.broken_flights, r
        assert r.connected_share >= CONNECTED_SHARE, r
    assert {r.family for r in results} == set(FAMILIES)


@pytest.mark.parametrize("hinge_at_start", [True, False])
@pytest.mark.parametrize("swing_left", [True, False])
def test_an_open_leaf_stands_beside_the_opening_at_any_angle(hinge_at_start, swing_left):
    """Square to the wall or flat against it, the leaf keeps off the clear width and out of the wall."""
    thickness, width, offset = 0.15, 0.7, 2.0
    for open_deg in np.linspace(*LEAF_OPEN_DEG, 19):
        door = Door(offset, width, 2.1, "open", open_deg=float(open_deg), hinge_at_start=hinge_at_start,
                    swing_left=swing_left)
        u, v = leaf_corners(thickness, door).T
        clear = (u > offset - width / 2 + 1e-9) & (u < offset + width / 2 - 1e-9)
        assert not clear.any(), open_deg
        side = 1.0 if swing_left else -1.0
        assert np.all(side * v >= thickness / 2), open_deg
        corners = np.c_[u, v]
        sides = np.linalg.norm(np.diff(np.r_[corners, corners[:1]], axis=0), axis=1)
        assert np.allclose(sides, [width, LEAF_M, width, LEAF_M])  # the leaf keeps its size at every angle

"""Routing on tiny hand-built navigation graphs: profiles, stairs, closures, targets, smoothing, snapping."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples
from scipy import ndimage

from app.errors import NoRoute, OutsideBuilding
from app.frame import LocalFrame
from app.graph.types import (
    NODE_FLOOR,
    NODE_STAIR,
    ClearanceRaster,
    NavGraph,
    assemble_graph,
    save_npz,
)
from app.outputs.route_geojson import route_from_dir
from app.profiles import ActorProfile, load_profile
from app.routing import BoxClosure, PolygonClosure, Router, closed_mask, turn_by_turn
from app.routing.sight import Sight

CELL_M = 0.05
PERSON, FIREFIGHTER, WHEELCHAIR = (load_profile(n) for n in ("person", "firefighter", "wheelchair"))


@dataclass
class Layer:
    """One walkable surface on the common grid: ``walkable`` [ix, iy] bool, ``z`` surface height [ix, iy]."""

    walkable: np.ndarray
    z: np.ndarray
    storey: int
    kind: int


def grid_graph(layers: list[Layer], headroom_m: float = 2.5) -> NavGraph:
    """A leaf-size graph: one node per walkable cell, face-adjacent edges within a layer and between layers
    where surfaces meet within 0.25 m. Clearance: distance to the nearest non-walkable cell, less a cell."""
    union = np.any([layer.walkable for layer in layers], axis=0)
    clearance = np.maximum(ndimage.distance_transform_edt(union) * CELL_M - CELL_M, 0.0)
    ids, xyz, storey, kind, node_layer, rasters = [], [], [], [], [], []
    start = 0
    for layer in layers:
        index = np.full(layer.walkable.shape, -1, np.int64)
        ix, iy = np.nonzero(layer.walkable)
        index[ix, iy] = start + np.arange(len(ix))
        start += len(ix)
        ids.append(index)
        xyz.append(np.column_stack([(ix + 0.5) * CELL_M, (iy + 0.5) * CELL_M, layer.z[ix, iy]]))
        storey += [layer.storey] * len(ix)
        kind += [layer.kind] * len(ix)
        node_layer += [len(rasters)] * len(ix)
        rasters.append(
            ClearanceRaster(
                storey=layer.storey,
                kind=layer.kind,
                origin_xy_m=np.zeros(2),
                cell_m=CELL_M,
                clearance_m=np.where(layer.walkable, clearance, 0.0).astype(np.float32),
                surface_z_m=np.where(layer.walkable, layer.z, np.nan).astype(np.float32),
                headroom_m=np.where(layer.walkable, headroom_m, 0.0).astype(np.float32),
            )
        )
    node_xyz = np.concatenate(xyz)
    node_kind = np.array(kind, np.int8)
    src, dst = [], []
    for a in ids:
        for b in ids:
            for dx, dy in ((1, 0), (0, 1)):
                u, v = a[: a.shape[0] - dx, : a.shape[1] - dy], b[dx:, dy:]
                ok = (u >= 0) & (v >= 0)
                src.append(u[ok])
                dst.append(v[ok])
    node_clearance = np.concatenate([clearance[layer.walkable] for layer in layers]).astype(np.float32)
    return assemble_graph(
        node_xyz=node_xyz,
        node_storey=np.array(storey, np.int16),
        node_kind=node_kind,
        node_size_m=np.full(len(node_xyz), CELL_M, np.float32),
        node_clearance_m=node_clearance,
        node_headroom_m=np.full(len(node_xyz), headroom_m, np.float32),
        node_layer=np.array(node_layer, np.int16),
        pair_a=np.concatenate(src),
        pair_b=np.concatenate(dst),
        max_step_m=0.25,
        clearance_rasters=tuple(rasters),
        leaf_size_m=CELL_M,
    )


def cells(x_m: float) -> int:
    return int(round(x_m / CELL_M))


def room(size_m: tuple[float, float], walls: list[tuple[float, float, float, float]] = ()) -> Layer:
    """A walled rectangle (walls one cell thick) with extra wall rectangles (x0, y0, x1, y1 in metres)."""
    walkable = np.zeros((cells(size_m[0]), cells(size_m[1])), bool)
    walkable[1:-1, 1:-1] = True
    for x0, y0, x1, y1 in walls:
        walkable[cells(x0) : cells(x1), cells(y0) : cells(y1)] = False
    return Layer(walkable, np.zeros(walkable.shape), 0, NODE_FLOOR)


def two_storeys() -> list[Layer]:
    """Storey 0 floor on x 0..4 m, a 1.2 m wide stair rising 1.5 m on x 4..7 m, storey 1 on x 7..11 m."""
    shape = (cells(11.0), cells(3.0))
    x = (np.arange(shape[0]) + 0.5) * CELL_M
    ground, stair, upper = (np.zeros(shape, bool) for _ in range(3))
    ground[1 : cells(4.0), 1:-1] = True
    stair[cells(4.0) : cells(7.0), 1 : cells(1.2)] = True
    upper[cells(7.0) : -1, 1:-1] = True
    stair_z = np.broadcast_to((np.floor((x - 4.0) / 0.3) + 1).clip(0, 10)[:, None] * 0.15, shape)
    return [
        Layer(ground, np.zeros(shape), 0, NODE_FLOOR),
        Layer(stair, stair_z.copy(), 0, NODE_STAIR),
        Layer(upper, np.full(shape, 1.5), 1, NODE_FLOOR),
    ]


def wall_distance_m(layer: Layer, xy: np.ndarray) -> np.ndarray:
    """Distance of points to the nearest non-walkable cell edge of ``layer`` (brute force over wall cells)."""
    wx, wy = np.nonzero(~layer.walkable)
    lo = np.column_stack([wx, wy]) * CELL_M
    gap = np.maximum(np.maximum(lo[None] - xy[:, None], xy[:, None] - (lo[None] + CELL_M)), 0.0)
    return np.linalg.norm(gap, axis=2).min(axis=1)


def densify(xyz: np.ndarray, spacing_m: float = 0.05) -> np.ndarray:
    pieces = [
        np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / spacing_m)) + 1))
        for a, b in zip(xyz[:-1], xyz[1:], strict=True)
    ]
    return np.concatenate(pieces)


def test_straight_route_in_an_open_room_is_the_straight_line() -> None:
    router = Router(grid_graph([room((6.0, 4.0))]))
    route = router.route(np.array([0.8, 0.8, 0.0]), np.array([5.2, 3.1, 0.0]), PERSON)
    assert route.length_m == pytest.approx(math.hypot(4.4, 2.3), rel=1e-3)
    assert len(route.xyz) == 2 and route.steps[-1] == "arrive"
    assert route.storeys == (0,) and not route.uses_stairs
    assert route.walking_time_s == pytest.approx(route.length_m / PERSON.walking_speed_mps)


def test_string_pulling_shortens_the_zig_zag_and_keeps_clearance() -> None:
    # an L: the graph path is a staircase of cell steps round the inner corner
    layer = room((6.0, 6.0), walls=[(2.0, 2.0, 6.0, 6.0)])
    router = Router(grid_graph([layer]))
    start, goal = np.array([5.5, 1.0, 0.0]), np.array([1.0, 5.5, 0.0])
    route = router.route(start, goal, PERSON)
    raw = router.route(start, goal, PERSON, smooth=False).length_m
    corner = np.array([2.0, 2.0]) - PERSON.radius_m / math.sqrt(2)  # round the inner corner at the radius
    taut = np.linalg.norm(corner - start[:2]) + np.linalg.norm(goal[:2] - corner)
    assert route.length_m < 0.97 * raw and len(route.xyz) <= 4
    assert taut - 1e-6 <= route.length_m <= 1.05 * taut
    clearance = wall_distance_m(layer, densify(route.xyz)[:, :2])
    assert clearance.min() >= PERSON.radius_m - CELL_M
    assert route.min_clearance_m >= PERSON.radius_m
    assert "turn right" in route.steps


def test_string_pulling_straightens_an_oblique_line() -> None:
    # at 22.5 degrees the 8-neighbour graph path is longest against the straight line (1 + 8 %)
    router = Router(grid_graph([room((6.0, 4.0))]))
    start, goal = np.array([0.5, 0.5, 0.0]), np.array([5.5, 0.5 + 5.0 * math.tan(math.radians(22.5)), 0.0])
    raw = router.route(start, goal, PERSON, smooth=False)
    route = router.route(start, goal, PERSON)
    assert raw.length_m > 1.05 * np.linalg.norm(goal - start)
    assert route.length_m == pytest.approx(np.linalg.norm(goal - start), rel=1e-6)


def test_detour_round_a_closure() -> None:
    router = Router(grid_graph([room((8.0, 4.0))]))
    start, goal = np.array([1.0, 2.0, 0.0]), np.array([7.0, 2.0, 0.0])
    fire = BoxClosure(np.array([3.5, 0.0, -1.0]), np.array([4.5, 3.0, 3.0]))  # open only at y > 3
    route = router.route(start, goal, PERSON, (fire,))
    samples = densify(route.xyz)
    assert not closed_mask(
        samples, np.zeros(len(samples)), (fire,), radius_m=PERSON.radius_m - 1e-3, height_m=PERSON.height_m
    ).any()
    assert route.length_m > 6.5
    assert samples[:, 1].max() > 3.0 + PERSON.radius_m - CELL_M
    # the same fire zone as a polygon gives the same detour
    polygon = PolygonClosure(np.array([[3.5, 0.0], [4.5, 0.0], [4.5, 3.0], [3.5, 3.0]]), -1.0, 3.0)
    assert router.route(start, goal, PERSON, (polygon,)).length_m == pytest.approx(route.length_m, rel=0.03)
    # a closure that seals the room leaves no route
    wall_of_fire = BoxClosure(np.array([3.5, -1.0, -1.0]), np.array([4.5, 5.0, 3.0]))
    with pytest.raises(NoRoute, match="closed"):
        router.route(start, goal, PERSON, (wall_of_fire,))


def test_firefighter_blocked_by_a_075_m_door_where_a_person_passes() -> None:
    # a partition at x = 3 m with one 0.75 m door
    layer = room((6.0, 4.0), walls=[(3.0, 0.0, 3.2, 1.5), (3.0, 2.25, 3.2, 4.0)])
    router = Router(grid_graph([layer]))
    start, goal = np.array([1.0, 2.0, 0.0]), np.array([5.0, 2.0, 0.0])
    route = router.route(start, goal, PERSON)
    assert route.min_clearance_m >= PERSON.radius_m
    with pytest.raises(NoRoute, match="firefighter"):
        router.route(start, goal, FIREFIGHTER)


def test_person_takes_the_stairs_and_wheelchair_has_no_route_upstairs() -> None:
    router = Router(grid_graph(two_storeys()))
    start, goal = np.array([1.0, 1.5, 0.0]), np.array([10.0, 1.5, 1.5])
    route = router.route(start, goal, PERSON)
    assert route.uses_stairs and route.storeys == (0, 1)
    assert "take the stairs up to storey 1" in route.steps
    assert route.xyz[-1, 2] == pytest.approx(1.5)
    flat = np.sum(np.linalg.norm(np.diff(route.xyz, axis=0), axis=1)) / PERSON.walking_speed_mps
    assert route.walking_time_s > flat  # stairs are slower
    with pytest.raises(NoRoute, match="stairs"):
        router.route(start, goal, WHEELCHAIR)
    down = router.route(goal, start, PERSON)
    assert "take the stairs down to storey 0" in down.steps
    assert down.length_m == pytest.approx(route.length_m, rel=0.02)


def test_riser_above_max_step_blocks_a_custom_profile() -> None:
    router = Router(grid_graph(two_storeys()))
    short_steps = ActorProfile("toddler", 0.3, 1.0, 0.1, True, 0.5, 0.2)
    with pytest.raises(NoRoute):
        router.route(np.array([1.0, 1.5, 0.0]), np.array([10.0, 1.5, 1.5]), short_steps)


def test_low_headroom_blocks_the_tall_actor_only() -> None:
    layer = room((6.0, 3.0), walls=[(3.0, 0.0, 3.2, 1.0)])
    graph = grid_graph([layer])
    low = (graph.node_xyz[:, 0] > 2.5) & (graph.node_xyz[:, 0] < 3.5)
    headroom = np.where(low, 1.9, 2.5).astype(np.float32)
    graph = NavGraph(
        **{
            **graph.__dict__,
            "node_headroom_m": headroom,
            "edge_headroom_m": np.minimum(headroom[graph.edge_src], headroom[graph.edge_dst]),
        }
    )
    router = Router(graph)
    start, goal = np.array([1.0, 1.5, 0.0]), np.array([5.0, 1.5, 0.0])
    assert router.route(start, goal, PERSON).length_m == pytest.approx(4.0, rel=1e-3)
    with pytest.raises(NoRoute, match="high"):
        router.route(start, goal, FIREFIGHTER)


def test_nearest_of_several_targets_is_nearest_along_the_path() -> None:
    # target 0 is 2 m away through a wall (detour ~12 m), target 1 is 5 m away in the open
    layer = room((10.0, 6.0), walls=[(3.0, 0.0, 3.2, 5.0)])
    router = Router(grid_graph([layer]))
    start = np.array([2.0, 1.0, 0.0])
    targets = np.array([[4.2, 1.0, 0.0], [2.0, 4.5, 0.0]])
    route = router.route(start, targets, PERSON)
    assert route.target_index == 1
    assert route.xyz[-1, :2] == pytest.approx(targets[1, :2])
    only_first = router.route(start, targets[:1], PERSON)
    assert only_first.length_m > route.length_m


def test_snapping_errors_and_snapping_to_space_where_the_actor_fits() -> None:
    layer = room((6.0, 4.0), walls=[(2.0, 1.0, 3.0, 3.0)])
    router = Router(grid_graph([layer]))
    with pytest.raises(OutsideBuilding, match="outside the building"):
        router.snap(np.array([20.0, 1.0, 0.0]), PERSON)
    with pytest.raises(OutsideBuilding, match="outside the building"):
        router.snap(np.array([1.0, 1.0, 9.0]), PERSON)
    with pytest.raises(OutsideBuilding, match="wall"):
        router.snap(np.array([2.5, 2.0, 0.0]), PERSON)
    # 0.1 m from the outer wall the firefighter does not fit; it is moved to where it does
    node, on_point = router.snap(np.array([1.0, 0.15, 0.0]), FIREFIGHTER)
    assert not on_point and router.graph.node_clearance_m[node] >= FIREFIGHTER.radius_m
    assert router.graph.node_xyz[node, 1] < 0.15 + FIREFIGHTER.radius_m + CELL_M


def test_point_above_an_upper_floor_snaps_to_that_floor_not_the_one_below() -> None:
    router = Router(grid_graph(two_storeys()))
    node, _ = router.snap(np.array([9.0, 1.5, 2.7]), PERSON)
    assert router.graph.node_storey[node] == 1


@settings(max_examples=examples(15), deadline=None)
@given(x=st.floats(2.0, 5.0), y=st.floats(0.5, 2.5), size=st.floats(0.2, 1.0))
def test_routes_never_touch_a_random_closure(x: float, y: float, size: float) -> None:
    router = _open_router()
    closure = BoxClosure(np.array([x, y, -1.0]), np.array([x + size, y + size, 3.0]))
    start, goal = np.array([0.8, 1.5, 0.0]), np.array([6.5, 2.0, 0.0])
    route = router.route(start, goal, PERSON, (closure,))
    samples = densify(route.xyz)
    assert not closed_mask(
        samples, np.zeros(len(samples)), (closure,), radius_m=PERSON.radius_m - 1e-3, height_m=PERSON.height_m
    ).any()
    assert route.length_m >= np.linalg.norm(goal - start) - 1e-6


_OPEN: list[Router] = []


def _open_router() -> Router:
    if not _OPEN:
        _OPEN.append(Router(grid_graph([room((7.5, 4.0))])))
    return _OPEN[0]


def test_turn_by_turn_names_turn_sides() -> None:
    xyz = np.array([[0.0, 0, 0], [4, 0, 0], [4, -3, 0], [6, -6, 0]])
    assert turn_by_turn(xyz, np.zeros(4, int), np.zeros(4, int)) == (
        "go 4 m",
        "turn right",
        "go 3 m",
        "turn slightly left",
        "go 4 m",
        "arrive",
    )


def test_route_from_dir_speaks_input_coordinates(tmp_path) -> None:
    save_npz(grid_graph(two_storeys()), tmp_path / "graph.npz")
    frame = LocalFrame(origin=np.array([85000.0, 445000.0, 10.0]), rotation_rad=math.radians(30.0))
    (tmp_path / "summary.json").write_text(
        json.dumps({"frame": {"origin": frame.origin.tolist(), "rotation_deg": 30.0}})
    )
    start_in, goal_in = frame.to_input(np.array([[1.0, 1.5, 0.0], [10.0, 1.5, 1.5]]))
    feature = route_from_dir(tmp_path, start_in.tolist(), goal_in.tolist(), "person")
    props = feature["properties"]
    assert feature["geometry"]["type"] == "LineString" and props["reachable"] and props["uses_stairs"]
    coordinates = np.array(feature["geometry"]["coordinates"])
    assert coordinates[0] == pytest.approx(start_in, abs=1e-3)
    assert coordinates[-1] == pytest.approx(goal_in, abs=1e-3)
    assert props["storeys"] == [0, 1] and props["profile"] == "person"
    assert props["length_m"] == pytest.approx(
        np.linalg.norm(np.diff(coordinates, axis=0), axis=1).sum(), abs=0.01
    )
    blocked = route_from_dir(tmp_path, start_in.tolist(), goal_in.tolist(), "wheelchair")
    assert blocked["geometry"] is None and blocked["properties"]["reachable"] is False
    assert "stairs" in blocked["properties"]["reason"]
    # an avoid box in input coordinates over the whole stair
    stair_in = frame.to_input(np.array([[4.0, 0.0, -0.5], [7.0, 3.0, 2.0]]))
    box = [*stair_in.min(axis=0), *stair_in.max(axis=0)]
    closed = route_from_dir(tmp_path, start_in.tolist(), goal_in.tolist(), "person", [box])
    assert closed["properties"]["reachable"] is False


@settings(max_examples=examples(25), deadline=None)
@given(
    st.integers(min_value=0, max_value=2**32 - 1),
    st.floats(min_value=0.0, max_value=0.4),
)
def test_search_lengths_match_networkx_on_random_rooms(seed: int, wall_share: float) -> None:
    """Unsmoothed routes are exact shortest paths: networkx's Dijkstra on the same filtered graph agrees."""
    import networkx as nx

    rng = np.random.default_rng(seed)
    walkable = np.zeros((24, 16), bool)
    walkable[1:-1, 1:-1] = rng.random((22, 14)) >= wall_share
    layer = Layer(walkable, np.zeros(walkable.shape), 0, NODE_FLOOR)
    router = Router(grid_graph([layer]))
    tiny = ActorProfile("narrow", 0.2, 1.0, 0.2, True, 1.0, 1.0)
    pg = router.profile_graph(tiny)
    coo = pg.csr.tocoo()
    reference = nx.Graph()
    reference.add_weighted_edges_from(zip(coo.row.tolist(), coo.col.tolist(), coo.data.tolist(), strict=True))
    nodes = np.flatnonzero(pg.node_allowed)
    if len(nodes) == 0:  # walls everywhere: nothing to route on
        return
    for a, b in rng.choice(nodes, size=(4, 2)):
        xyz = router.graph.node_xyz
        try:
            route = router.route(xyz[a], xyz[b], tiny, smooth=False)
        except NoRoute:
            assert not (reference.has_node(a) and reference.has_node(b) and nx.has_path(reference, a, b))
            continue
        expected = 0.0 if a == b else nx.dijkstra_path_length(reference, int(a), int(b))
        assert route.length_m == pytest.approx(expected, abs=1e-6)


def test_route_starts_at_a_standable_query_point_whose_node_is_too_tight() -> None:
    # a coarse node's clearance is the least over its footprint: here the start's node is marked too
    # tight for a person although the raster cell under the point has room, so the search starts from a
    # neighbour; the route must still begin at the point itself and run straight to the visible goal
    graph = grid_graph([room((6.0, 4.0))])
    start, goal = np.array([1.01, 1.02, 0.0]), np.array([5.2, 3.1, 0.0])
    own = np.flatnonzero(np.abs(graph.node_xyz[:, :2] - start[:2]).max(axis=1) <= CELL_M / 2)
    clearance = graph.node_clearance_m.copy()
    clearance[own] = 0.1
    graph = NavGraph(
        **{
            **graph.__dict__,
            "node_clearance_m": clearance,
            "edge_clearance_m": np.minimum(clearance[graph.edge_src], clearance[graph.edge_dst]),
        }
    )
    router = Router(graph)
    node, stands = router.snap(start, PERSON)
    assert stands and node not in own
    route = router.route(start, goal, PERSON)
    assert route.xyz[0, :2].tolist() == start[:2].tolist()
    assert route.xyz[-1, :2].tolist() == goal[:2].tolist()
    assert len(route.xyz) == 2
    assert route.length_m == pytest.approx(np.linalg.norm(goal - start), rel=1e-9)


def test_a_point_the_body_does_not_fit_at_moves_only_to_the_nearest_cell_where_it_fits() -> None:
    layer = room((6.0, 4.0))
    router = Router(grid_graph([layer]))
    start, goal = np.array([1.02, 0.12, 0.0]), np.array([5.0, 2.0, 0.0])
    _, stands = router.snap(start, FIREFIGHTER)
    assert not stands
    route = router.route(start, goal, FIREFIGHTER)
    moved_m = np.linalg.norm(route.xyz[0, :2] - start[:2])
    # the nearest cell centre with room for the body, by brute force over the raster
    ix, iy = np.nonzero(router.graph.clearance_rasters[0].clearance_m >= FIREFIGHTER.radius_m - 1e-6)
    centres = (np.column_stack([ix, iy]) + 0.5) * CELL_M
    assert moved_m == pytest.approx(np.linalg.norm(centres - start[:2], axis=1).min(), abs=1e-9)
    assert wall_distance_m(layer, route.xyz[:1, :2])[0] >= FIREFIGHTER.radius_m - CELL_M


@settings(max_examples=examples(10), deadline=None)
@given(seed=st.integers(0, 10_000))
def test_sight_lines_in_one_batch_match_lines_tested_one_by_one(seed: int) -> None:
    # lines of one batch must not leak into each other (a step or a wall at the seam between two lines)
    graph = grid_graph(two_storeys())
    router = Router(graph)
    rng = np.random.default_rng(seed)
    closure = BoxClosure(np.array([2.0, 1.0, -1.0]), np.array([2.6, 1.6, 3.0]))
    boxes = ([0.3, 0.3, 3.7, 2.7], [4.05, 0.3, 6.95, 0.9], [7.3, 0.3, 10.7, 2.7])  # walkable part per layer
    for layer, (x0, y0, x1, y1) in enumerate(boxes):
        a, b = (
            np.column_stack([rng.uniform(x0, x1, 12), rng.uniform(y0, y1, 12), np.zeros(12)]) for _ in "ab"
        )
        a[-3:, :2] = rng.uniform(-0.5, 11.5, (3, 2))  # some lines leave the layer or the raster
        b[:4, :2] = a[:4, :2] + rng.uniform(-0.4, 0.4, (4, 2))  # short lines too
        for closures in ((), (closure,)):
            batch = router._sight.sight_lines(layer, a, b, PERSON, closures)
            alone = [
                router._sight.line_of_sight(layer, p, q, PERSON, closures) for p, q in zip(a, b, strict=True)
            ]
            assert [None if math.isnan(c) else c for c in batch] == alone
    stair = router._sight.sight_lines(1, np.array([[4.1, 0.6, 0.0]]), np.array([[6.9, 0.6, 0.0]]), PERSON, ())
    assert np.isfinite(stair).all()  # risers of 0.15 m are within a person's step
    wall = router._sight.sight_lines(0, np.array([[1.0, 1.5, 0.0]]), np.array([[5.0, 1.5, 0.0]]), PERSON, ())
    assert np.isnan(wall).all()  # the ground floor ends at x = 4 m


def _sight_by_sample(raster: ClearanceRaster, a: np.ndarray, b: np.ndarray, profile: ActorProfile) -> float:
    """One line sampled every half cell, sample by sample: the brute-force reference of ``sight_lines``."""
    start, end = ((np.asarray(p[:2]) - raster.origin_xy_m) / raster.cell_m for p in (a, b))
    if not all(np.all((p >= 0) & (p < raster.shape)) for p in (start, end)):
        return math.nan
    n = max(2, math.ceil(2 * math.hypot(*(end - start))) + 1)
    least, previous_z = math.inf, None
    for k in range(n):
        i, j = np.floor(start + k / (n - 1) * (end - start)).astype(int)
        z = float(raster.surface_z_m[i, j])
        fits = (
            math.isfinite(z)
            and raster.clearance_m[i, j] >= profile.radius_m - 1e-6
            and raster.headroom_m[i, j] >= profile.height_m - 1e-6
        )
        if not fits or (previous_z is not None and abs(z - previous_z) > profile.max_step_m + 1e-6):
            return math.nan
        least, previous_z = min(least, float(raster.clearance_m[i, j])), z
    return least


@settings(max_examples=examples(15), deadline=None)
@given(seed=st.integers(0, 10_000))
def test_sight_lines_match_sample_by_sample_reference_near_steps(seed: int) -> None:
    # terraces of random height (some steps above a person's, some within) and pillars: the per-profile
    # raster that skips surface reads away from steps must give the same answer as every sample checked
    rng = np.random.default_rng(seed)
    nx, ny = 40, 30
    terrace = np.repeat(rng.choice([0.0, 0.1, 0.25, 0.4], size=(4, 3)), 10, axis=0).repeat(10, axis=1)
    walkable = np.ones((nx, ny), bool)
    walkable[rng.integers(0, nx, 6), rng.integers(0, ny, 6)] = False
    clearance = ndimage.distance_transform_edt(walkable) * CELL_M
    raster = ClearanceRaster(
        storey=0,
        kind=NODE_FLOOR,
        origin_xy_m=np.array([1.0, -0.5]),
        cell_m=CELL_M,
        clearance_m=clearance.astype(np.float32),
        surface_z_m=np.where(walkable, terrace, np.nan).astype(np.float32),
        headroom_m=np.where(walkable, 2.5, 0.0).astype(np.float32),
    )
    sight = Sight(type("Rasters", (), {"clearance_rasters": (raster,)})())  # only the rasters are read
    lo, hi = raster.origin_xy_m, raster.origin_xy_m + np.array([nx, ny]) * CELL_M
    a, b = (np.column_stack([rng.uniform(lo - 0.1, hi + 0.1, (40, 2)), np.zeros(40)]) for _ in "ab")
    b[:10, :2] = a[:10, :2] + rng.uniform(-0.3, 0.3, (10, 2))  # short lines, often within one terrace
    for profile in (PERSON, FIREFIGHTER):
        got = sight.sight_lines(0, a, b, profile, ())
        expected = [_sight_by_sample(raster, p, q, profile) for p, q in zip(a, b, strict=True)]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)

"""Graph building on tiny hand-built octrees: floor nodes from the cut, doors, stairs in all directions."""

from __future__ import annotations

import dataclasses

import networkx as nx
import numpy as np
import pytest
from graph_scenes import LEAF_M, STOREY_M, plan_point, scene, stair_scene, storey

from app.config import GraphConfig
from app.constants import LeafClass
from app.errors import InvalidConfig
from app.graph.build import build_graph
from app.graph.types import EDGE_STAIR, EDGE_TRANSITION, NODE_FLOOR, NavGraph, load_npz, save_npz

FLOOR, WALL, OBSTACLE = LeafClass.FLOOR, LeafClass.WALL, LeafClass.OBSTACLE
CFG = GraphConfig()


def usable(
    graph: NavGraph, *, width_m: float, height_m: float, max_step_m: float, stairs: bool = True
) -> nx.Graph:
    """The graph an actor may use (the profile filter of the NavGraph contract)."""
    node_ok = (graph.node_clearance_m >= width_m / 2) & (graph.node_headroom_m >= height_m)
    edge_ok = node_ok[graph.edge_src] & node_ok[graph.edge_dst] & (graph.edge_step_m <= max_step_m)
    if not stairs:
        edge_ok &= (graph.edge_kind != EDGE_STAIR) & (graph.edge_kind != EDGE_TRANSITION)
    g = nx.Graph()
    g.add_nodes_from(np.flatnonzero(node_ok).tolist())
    g.add_edges_from(zip(graph.edge_src[edge_ok].tolist(), graph.edge_dst[edge_ok].tolist(), strict=True))
    return g


def nearest_node(graph: NavGraph, x: float, y: float, storey_number: int) -> int:
    on = np.flatnonzero(graph.node_storey == storey_number)
    return int(on[np.argmin(np.hypot(graph.node_xyz[on, 0] - x, graph.node_xyz[on, 1] - y))])


def room(boxes=(), *, size_m: float = 3.0) -> tuple:
    """A square floor slab with walls around it, plus ``boxes``."""
    walls = [
        ((-0.1, -0.1, 0), (size_m + 0.1, 0, 2.7)),
        ((-0.1, size_m, 0), (size_m + 0.1, size_m + 0.1, 2.7)),
        ((-0.1, 0, 0), (0, size_m, 2.7)),
        ((size_m, 0, 0), (size_m + 0.1, size_m, 2.7)),
    ]
    return scene([((0, 0, -0.05), (size_m, size_m, 0), FLOOR), *[(lo, hi, WALL) for lo, hi in walls], *boxes])


def footprint_overlaps(graph: NavGraph, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    half = graph.node_size_m / 2 - 1e-6
    x, y = graph.node_xyz[:, 0], graph.node_xyz[:, 1]
    return (x + half > x0) & (x - half < x1) & (y + half > y0) & (y - half < y1)


def test_nodes_avoid_a_table_and_headroom_under_it_is_small():
    table = [((1.0, 1.0, 0.72), (1.8, 1.6, 0.75), OBSTACLE)]
    table += [((x, y, 0), (x + 0.05, y + 0.05, 0.72), OBSTACLE) for x in (1.0, 1.75) for y in (1.0, 1.55)]
    octree, leaf_class = room(table)
    graph = build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=CFG)
    assert not footprint_overlaps(graph, 1.0, 1.0, 1.8, 1.6).any()
    assert footprint_overlaps(graph, 0.2, 0.2, 2.8, 2.8).sum() > 50
    raster = graph.clearance_rasters[0]
    ix, iy = ((np.array([1.4, 1.3]) - raster.origin_xy_m) / LEAF_M).astype(int)
    low = build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=dataclasses.replace(CFG, min_headroom_m=0.5))
    under = low.clearance_rasters[0]
    assert 0.6 <= under.headroom_m[ix, iy] <= 0.75  # standable for a crawler, not for a person
    assert raster.headroom_m[ix, iy] == 0.0 and np.isnan(raster.surface_z_m[ix, iy])
    near = np.flatnonzero(footprint_overlaps(graph, 0.9, 0.9, 1.9, 1.7))
    # conservative: no node is clearer than the distance from its cell centres to the table's cell centres
    inset = (graph.node_size_m[near] - LEAF_M) / 2
    x, y = graph.node_xyz[near, 0], graph.node_xyz[near, 1]
    gap_x = np.maximum(0, np.maximum(1.0 - x - inset, x - inset - 1.8)) + LEAF_M / 2
    gap_y = np.maximum(0, np.maximum(1.0 - y - inset, y - inset - 1.6)) + LEAF_M / 2
    assert near.size and (graph.node_clearance_m[near] <= np.hypot(gap_x, gap_y) + 1e-6).all()
    assert graph.node_clearance_m[near].min() < LEAF_M  # the cells touching the table


def test_hanging_obstacle_limits_headroom():
    octree, leaf_class = room([((1.0, 0.0, 1.5), (2.0, 3.0, 1.6), OBSTACLE)])  # a low beam across the room
    graph = build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=CFG)
    under = footprint_overlaps(graph, 1.1, 0.5, 1.9, 2.5)
    assert under.any() and np.allclose(graph.node_headroom_m[under], 1.5, atol=0.051)
    assert (graph.node_clearance_m[under] == 0).all()  # in the body's height range
    assert graph.node_headroom_m[footprint_overlaps(graph, 0.2, 0.5, 0.8, 2.5)].min() >= 2.5 - 1e-6


@pytest.mark.parametrize(("door_m", "expected_m"), [(0.9, 0.45), (0.75, 0.375)])
def test_door_stays_open_with_half_its_width_as_clearance(door_m, expected_m):
    door_x0 = 1.03  # not on the leaf grid
    wall = [
        ((0, 1.5, 0), (door_x0, 1.7, 2.7), WALL),
        ((door_x0 + door_m, 1.5, 0), (3.0, 1.7, 2.7), WALL),
        ((door_x0, 1.5, 2.1), (door_x0 + door_m, 1.7, 2.7), WALL),
    ]
    octree, leaf_class = room(wall)
    graph = build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=CFG)
    in_door = np.flatnonzero(footprint_overlaps(graph, door_x0, 1.55, door_x0 + door_m, 1.65))
    assert in_door.size
    assert abs(graph.node_clearance_m[in_door].max() - expected_m) <= LEAF_M / 2 + 1e-3
    assert graph.node_headroom_m[in_door].min() >= 2.0
    assert not footprint_overlaps(graph, 0.0, 1.55, door_x0 - LEAF_M, 1.65).any()
    south, north = nearest_node(graph, 1.5, 0.5, 0), nearest_node(graph, 1.5, 2.5, 0)
    assert nx.has_path(usable(graph, width_m=0.5, height_m=1.8, max_step_m=0.21), south, north)
    firefighter = usable(graph, width_m=0.8, height_m=2.0, max_step_m=0.21)
    assert nx.has_path(firefighter, south, north) == (door_m > 0.8)


def test_open_space_gets_few_large_nodes():
    octree, leaf_class = room(size_m=6.0)
    graph = build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=CFG)
    standable_cells = int(np.isfinite(graph.clearance_rasters[0].surface_z_m).sum())
    assert standable_cells > 0.9 * (6.0 / LEAF_M) ** 2
    assert graph.n_nodes * 5 <= standable_cells
    assert graph.node_size_m.max() >= 0.4 - 1e-6
    area = float((graph.node_size_m.astype(np.float64) ** 2).sum())
    assert area == pytest.approx(standable_cells * LEAF_M**2, rel=1e-6)  # nodes tile the standable cells


@pytest.mark.parametrize("direction", ["+x", "-x", "+y", "-y"])
def test_flight_in_any_direction_joins_two_storeys(direction):
    octree, leaf_class, storeys, flight = stair_scene(direction)
    graph = build_graph(octree, leaf_class, storeys, [flight], cfg=CFG)
    assert (graph.edge_kind == EDGE_STAIR).sum() > 100
    assert (graph.edge_kind == EDGE_TRANSITION).sum() >= 2 * 10  # both ends, across the flight's width
    person = usable(graph, width_m=0.5, height_m=1.8, max_step_m=0.21)
    bottom = nearest_node(graph, *plan_point(direction, 0.4, 1.0), 0)
    top = nearest_node(graph, *plan_point(direction, 6.0, 1.0), 1)
    assert graph.node_xyz[top, 2] == pytest.approx(STOREY_M)
    path = nx.shortest_path(person, bottom, top)
    steps = np.abs(np.diff(graph.node_xyz[path, 2]))
    assert steps.max() <= 0.21 and graph.node_kind[path].max() == 1
    # the flight's middle is as clear as half its width; its sides are its edges
    stair = graph.node_kind == 1
    assert 0.45 <= graph.node_clearance_m[stair].max() <= 0.55
    wheelchair = usable(graph, width_m=0.9, height_m=1.5, max_step_m=0.03, stairs=False)
    assert not (
        wheelchair.has_node(bottom) and wheelchair.has_node(top) and nx.has_path(wheelchair, bottom, top)
    )


def test_contract_shapes_and_npz_round_trip(tmp_path):
    octree, leaf_class, storeys, flight = stair_scene("+x")
    graph = build_graph(octree, leaf_class, storeys, [flight], cfg=CFG)
    assert (graph.edge_src < graph.edge_dst).all()
    assert np.unique(graph.edge_src * graph.n_nodes + graph.edge_dst).size == graph.n_edges
    assert np.allclose(
        graph.edge_clearance_m,
        np.minimum(graph.node_clearance_m[graph.edge_src], graph.node_clearance_m[graph.edge_dst]),
    )
    lengths = np.linalg.norm(graph.node_xyz[graph.edge_src] - graph.node_xyz[graph.edge_dst], axis=1)
    assert np.allclose(graph.edge_length_m, lengths, atol=1e-5)
    assert {r.kind for r in graph.clearance_rasters} == {0, 1} and len(graph.clearance_rasters) == 3
    floor_nodes = graph.node_kind == NODE_FLOOR
    assert set(graph.node_storey[floor_nodes].tolist()) == {0, 1}
    save_npz(graph, tmp_path / "graph.npz")
    loaded = load_npz(tmp_path / "graph.npz")
    assert_graphs_equal(loaded, graph)


def assert_graphs_equal(a: NavGraph, b: NavGraph) -> None:
    for field in dataclasses.fields(NavGraph):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == "clearance_rasters":
            assert len(x) == len(y)
            for ra, rb in zip(x, y, strict=True):
                assert (ra.storey, ra.kind, ra.cell_m) == (rb.storey, rb.kind, rb.cell_m)
                for name in ("origin_xy_m", "clearance_m", "surface_z_m", "headroom_m"):
                    np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name))
        elif isinstance(y, np.ndarray):
            assert x.dtype == y.dtype, field.name
            np.testing.assert_array_equal(x, y, err_msg=field.name)
        else:
            assert x == y


def test_invalid_config_is_rejected():
    octree, leaf_class = room()
    with pytest.raises(InvalidConfig, match="cut_multiple"):
        build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=dataclasses.replace(CFG, cut_multiple=6))
    with pytest.raises(ValueError, match="leaf_class"):
        build_graph(octree, leaf_class[:-1], [storey(0, 0.0)], cfg=CFG)


def test_flight_with_a_tread_in_a_scan_shadow_still_joins_the_storeys():
    # the tread's surface is unknown, so it is filled from its neighbours: a double riser (0.35 m); the
    # steps are allowed here, the test is about the support of the shadowed cells
    octree, leaf_class, storeys, flight = stair_scene("+y", missing_steps=(8,))
    graph = build_graph(octree, leaf_class, storeys, [flight], cfg=dataclasses.replace(CFG, max_step_m=0.4))
    person = usable(graph, width_m=0.5, height_m=1.8, max_step_m=0.4)
    bottom = nearest_node(graph, *plan_point("+y", 0.4, 1.0), 0)
    top = nearest_node(graph, *plan_point("+y", 6.0, 1.0), 1)
    assert nx.has_path(person, bottom, top)


def test_flight_nodes_beyond_its_ends_stand_on_the_floor():
    # the stair stage reports the flight one leaf short at its foot: the cell holding the first riser lies
    # beyond the footprint, where the foot is still on the floor
    octree, leaf_class, storeys, flight = stair_scene("+x")
    x0, y0, x1, y1 = flight.footprint_m
    short = dataclasses.replace(flight, footprint_m=(x0 + LEAF_M, y0, x1, y1))
    graph = build_graph(octree, leaf_class, storeys, [short], cfg=CFG)
    stair = graph.node_kind == 1
    foot = stair & (graph.node_xyz[:, 0] < x0 + LEAF_M)
    assert foot.any()
    np.testing.assert_allclose(graph.node_xyz[foot, 2], 0.0, atol=1e-6)


def test_a_passage_wider_than_twice_the_clearance_cap_stays_open_to_a_wheelchair():
    # a 1 m deep passage 1.12 m wide (beside a flight): its middle is 0.56 m clear, above the clearance cap
    # but less than the cap plus the spread a block may have, so blocks there could all be < 0.45 m
    x0, width = 1.02, 1.12
    walls = [
        ((0, 1.0, 0), (x0, 2.0, 2.7), WALL),
        ((x0 + width, 1.0, 0), (3.0, 2.0, 2.7), WALL),
    ]
    octree, leaf_class = room(walls)
    graph = build_graph(octree, leaf_class, [storey(0, 0.0)], cfg=CFG)
    wheelchair = usable(graph, width_m=0.9, height_m=1.5, max_step_m=0.03, stairs=False)
    nodes = np.array(sorted(wheelchair.nodes))
    y = graph.node_xyz[nodes, 1]
    south, north = int(nodes[np.argmin(y)]), int(nodes[np.argmax(y)])
    assert graph.node_xyz[south, 1] < 1.0 < 2.0 < graph.node_xyz[north, 1]
    assert nx.has_path(wheelchair, south, north)

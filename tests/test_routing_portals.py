"""Portal tables: the table answer is an exact shortest path (brute-force Dijkstra agrees) on random
multi-layer graphs, between storeys and on one storey, to the nearest of several targets, also where the
shortest path between two points of one floor leaves that floor."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples
from scipy.sparse.csgraph import dijkstra
from test_routing import CELL_M, PERSON, Layer, cells, grid_graph, two_storeys

from app.graph.types import NODE_FLOOR, NODE_STAIR
from app.profiles import ActorProfile
from app.routing import Router
from app.routing.portals import portal_nodes, table_path
from app.routing.router import TABLES_AFTER_QUERIES

NARROW = ActorProfile("narrow", 0.2, 1.0, 0.2, True, 1.0, 1.0)


def split_floor_with_bridge() -> list[Layer]:
    """One floor cut in two by a wall at x 2.0..2.2 m, whose halves meet only over a raised bridge layer
    (z 0.1 m) across the wall: between the halves every path leaves the floor's layer."""
    shape = (cells(4.0), cells(2.0))
    floor, bridge = np.zeros(shape, bool), np.zeros(shape, bool)
    floor[1:-1, 1:-1] = True
    floor[cells(2.0) : cells(2.2), :] = False
    bridge[cells(1.9) : cells(2.3), cells(0.6) : cells(1.4)] = True
    floor &= ~bridge
    return [
        Layer(floor, np.zeros(shape), 0, NODE_FLOOR),
        Layer(bridge, np.full(shape, 0.1), 0, NODE_STAIR),
    ]


def path_length(csr, path: list[int]) -> float:  # noqa: ANN001 - scipy sparse matrix
    """Sum of the edge lengths along ``path``; fails if two consecutive nodes are not joined by an edge."""
    weights = [csr[a, b] for a, b in zip(path[:-1], path[1:], strict=True)]
    assert all(w > 0 for w in weights), "consecutive path nodes must share an edge"
    return float(sum(weights))


def check_exact(router: Router, profile: ActorProfile, rng: np.random.Generator, queries: int) -> int:
    """Random start and 1..3 goals in the start's component; returns the number of same-layer queries."""
    pg, tables = router.profile_graph(profile), router.portal_tables(profile)
    assert tables is not None
    layer = router.graph.node_layer
    nodes = np.flatnonzero(pg.node_allowed)
    same = 0
    for _ in range(queries):
        start = int(rng.choice(nodes))
        pool = nodes[pg.component[nodes] == pg.component[start]]
        goals = np.unique(rng.choice(pool, size=int(rng.integers(1, 4))))
        same += int(np.any(layer[goals] == layer[start]))
        reference = dijkstra(pg.csr, indices=start)[goals].min()
        path = table_path(tables, pg.search, start, goals)
        assert path is not None and path[0] == start and path[-1] in goals
        assert path_length(pg.csr, path) == pytest.approx(reference, rel=1e-5, abs=1e-6)
        searched = pg.search.path(start, goals)
        assert searched is not None and searched[0][0] == start and searched[0][-1] in goals
        assert path_length(pg.csr, searched[0]) == pytest.approx(reference, rel=1e-5, abs=1e-6)
        assert searched[1] == pytest.approx(reference, rel=1e-5, abs=1e-6)
    return same


@settings(max_examples=examples(12), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), obstacles=st.integers(0, 4))
def test_table_paths_are_shortest_on_random_two_storey_graphs(seed: int, obstacles: int) -> None:
    rng = np.random.default_rng(seed)
    layers = two_storeys()
    for layer, x0 in ((layers[0], 0.3), (layers[2], 7.3)):  # random boxes on both floors, off the stair
        for _ in range(obstacles):
            x, y = cells(x0 + rng.uniform(0, 3.0)), cells(rng.uniform(0.2, 2.5))
            layer.walkable[x : x + cells(rng.uniform(0.2, 0.8)), y : y + cells(rng.uniform(0.2, 0.8))] = False
    router = Router(grid_graph(layers))
    assert len(router.portal_tables(NARROW).portals) > 0  # type: ignore[union-attr]
    assert check_exact(router, NARROW, rng, 12) > 0


def test_same_floor_route_over_a_bridge_uses_the_portals() -> None:
    layers = split_floor_with_bridge()
    router = Router(grid_graph(layers))
    graph, tables = router.graph, router.portal_tables(NARROW)
    assert tables is not None
    floor = np.flatnonzero((graph.node_layer == 0) & router.profile_graph(NARROW).node_allowed)
    west = floor[graph.node_xyz[floor, 0] < 1.0]
    east = floor[graph.node_xyz[floor, 0] > 3.0]
    path = table_path(tables, router.profile_graph(NARROW).search, int(west[0]), east[:1])
    assert path is not None and np.any(graph.node_layer[path] == 1)  # over the bridge
    check_exact(router, NARROW, np.random.default_rng(3), 20)


def test_portals_cover_every_edge_between_layers() -> None:
    router = Router(grid_graph(two_storeys()))
    pg = router.profile_graph(PERSON)
    tables = router.portal_tables(PERSON)
    assert tables is not None
    portals = set(tables.portals.tolist())
    layer = router.graph.node_layer
    cross = layer[pg.row] != layer[pg.csr.indices]
    assert cross.any()
    for a, b in zip(pg.row[cross].tolist(), pg.csr.indices[cross].tolist(), strict=True):
        assert a in portals or b in portals
    assert len(portals) < len(set(pg.row[cross].tolist()))  # one side per pair of layers, not both
    assert portal_nodes(np.array([0]), np.array([1]), np.array([0, 0])).size == 0  # one layer: none


def test_router_answers_from_tables_after_the_first_query_and_matches_the_search() -> None:
    router = Router(grid_graph(two_storeys()))
    start, goal = np.array([1.0, 1.5, 0.0]), np.array([10.0, 1.5, 1.5])
    searched = router.route(start, goal, PERSON, smooth=False)
    assert PERSON not in router._tables  # a one-shot query is searched, no tables built
    for _ in range(TABLES_AFTER_QUERIES):
        tabled = router.route(start, goal, PERSON, smooth=False)
    assert PERSON in router._tables
    assert tabled.length_m == pytest.approx(searched.length_m, abs=1e-6)
    several = np.array([[10.0, 1.5, 1.5], [2.0, 2.5, 0.0], [9.0, 0.5, 1.5]])
    nearest = router.route(start, several, PERSON, smooth=False)
    assert nearest.target_index == 1 and nearest.length_m < 1.6 + CELL_M * 4


def test_tables_over_the_memory_cap_are_not_built_and_queries_search() -> None:
    router = Router(grid_graph(two_storeys()))
    pg = router.profile_graph(PERSON)
    from app.routing.portals import build_portal_tables

    assert build_portal_tables(pg.csr, pg.row, router.graph.node_layer, max_bytes=1000.0) is None

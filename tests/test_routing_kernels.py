"""The compiled routing kernels against plain references: snapping, A* with blocked nodes and on one layer,
string pulling and tightening, closures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from test_routing import PERSON, Layer, cells, grid_graph, room, two_storeys

from app.graph.types import NODE_FLOOR
from app.profiles import ActorProfile
from app.routing import BoxClosure, PolygonClosure, Router, closed_mask
from app.routing.smoothing import drop_collinear, pull_string, tighten
from app.routing.snapping import NodeGrid

NARROW = ActorProfile("narrow", 0.2, 1.0, 0.2, True, 1.0, 1.0)


def node_under_by_brute_force(
    xyz: np.ndarray, half: np.ndarray, point: np.ndarray, tolerance: float, below: float, above: float
) -> int:
    """Every node checked: the highest surface under the point (within 5 cm), closest footprint, lowest id."""
    offset = np.abs(xyz[:, :2] - point[:2]).max(axis=1) - half
    under = point[2] - xyz[:, 2]
    keep = np.flatnonzero((offset <= tolerance) & (under >= -below) & (under <= above))
    if len(keep) == 0:
        return -1
    top = keep[under[keep] <= under[keep].min() + 0.05]
    closest = top[offset[top] == offset[top].min()]
    return int(closest.min())


@settings(max_examples=examples(30), deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_node_grid_finds_the_node_under_a_point_like_a_scan_of_every_node(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    size = rng.choice([0.05, 0.1, 0.4, 1.6], n)
    xyz = np.column_stack([rng.uniform(0, 8, n), rng.uniform(-3, 3, n), rng.choice([0.0, 0.15, 3.0], n)])
    grid = NodeGrid.of(xyz, size.astype(np.float32))
    for _ in range(40):
        point = np.array([rng.uniform(-1, 9), rng.uniform(-4, 4), rng.uniform(-0.5, 5)])
        expected = node_under_by_brute_force(xyz, size / 2, point, 0.1, 0.3, 2.5)
        assert grid.node_under(point, 0.1, 0.3, 2.5) == expected


def _reference_lengths(router: Router, profile: ActorProfile, start: int, keep: np.ndarray) -> np.ndarray:
    """Dijkstra from ``start`` on the profile graph restricted to the nodes ``keep`` (n,) bool."""
    coo = router.profile_graph(profile).csr.tocoo()
    both = keep[coo.row] & keep[coo.col]
    reduced = csr_matrix((coo.data[both], (coo.row[both], coo.col[both])), shape=coo.shape)
    return dijkstra(reduced, indices=start)


@settings(max_examples=examples(10), deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_astar_with_blocked_nodes_and_on_one_layer_matches_dijkstra_on_the_reduced_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    router = Router(grid_graph(two_storeys()))
    pg, layer = router.profile_graph(NARROW), router.graph.node_layer
    nodes = np.flatnonzero(pg.node_allowed)
    blocked = np.zeros(router.graph.n_nodes, bool)
    centre = router.graph.node_xyz[rng.choice(nodes), :2]
    blocked[np.abs(router.graph.node_xyz[:, :2] - centre).max(axis=1) < rng.uniform(0.1, 0.6)] = True
    for _ in range(6):
        start = int(rng.choice(nodes[~blocked[nodes]]))
        goals = np.unique(rng.choice(nodes[~blocked[nodes]], size=int(rng.integers(1, 4))))
        reference = _reference_lengths(router, NARROW, start, ~blocked)[goals].min()
        found = pg.search.path(start, goals, blocked=blocked)
        if not np.isfinite(reference):
            assert found is None
            continue
        assert found is not None and found[0][0] == start and found[0][-1] in goals
        assert not blocked[found[0]].any()
        assert found[1] == pytest.approx(reference, rel=1e-6, abs=1e-9)
        on_layer = layer[start]
        local_goals = goals[layer[goals] == on_layer]
        if len(local_goals):
            local = _reference_lengths(router, NARROW, start, layer == on_layer)[local_goals].min()
            kept = pg.search.path(start, local_goals, layer=int(on_layer))
            assert (kept is None) == (not np.isfinite(local))
            if kept is not None:
                assert np.all(layer[kept[0]] == on_layer) and kept[1] == pytest.approx(local, rel=1e-6)
                if local > 0:  # a limit below the shortest length finds nothing
                    short = 0.5 * local
                    assert pg.search.path(start, local_goals, layer=int(on_layer), limit_m=short) is None


def test_pulled_string_keeps_only_segments_the_body_fits_along() -> None:
    # a room with two pillars: the graph path zig-zags, the pulled path must see from vertex to vertex
    router = Router(grid_graph([room((6.0, 4.0), [(1.5, 0.0, 1.8, 2.6), (3.5, 1.4, 3.8, 4.0)])]))
    route = router.route(np.array([0.5, 0.5, 0.0]), np.array([5.5, 3.5, 0.0]), PERSON, smooth=False)
    layer = np.zeros(len(route.xyz), np.int64)
    legs = np.full(len(route.xyz) - 1, 10.0)
    keep = drop_collinear(route.xyz, layer)
    assert len(keep) < len(route.xyz)
    xyz = route.xyz[keep]
    kept, clearance = pull_string(router._sight, layer[keep], xyz, legs[: len(keep) - 1], PERSON, ())
    assert kept[0] == 0 and kept[-1] == len(xyz) - 1 and np.all(np.diff(kept) > 0)
    sight = router._sight.sight_lines(0, xyz[kept[:-1]], xyz[kept[1:]], PERSON, ())
    shortcut = np.diff(kept) > 1
    assert shortcut.any() and np.isfinite(sight[shortcut]).all()
    # a shortcut carries its sight line's clearance, a kept leg of the path its given bound
    np.testing.assert_allclose(np.asarray(clearance), np.where(shortcut, sight, 10.0))
    pulled = xyz[kept].copy()
    before = np.linalg.norm(np.diff(pulled, axis=0), axis=1).sum()
    tightened = tighten(router._sight, np.zeros(len(pulled), np.int64), pulled, clearance, PERSON, ())
    after = np.linalg.norm(np.diff(pulled, axis=0), axis=1).sum()
    assert after <= before + 1e-9
    np.testing.assert_allclose(tightened, router._sight.sight_lines(0, pulled[:-1], pulled[1:], PERSON, ()))


def test_closure_kernel_matches_plain_geometry() -> None:
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    closures = (
        PolygonClosure(square, z_min_m=0.0, z_max_m=3.0),
        BoxClosure(np.array([5.0, 5.0, 0.0]), np.array([6.0, 6.0, 1.0])),
    )
    points = np.array(
        [
            [1.0, 1.0, 0.0],  # inside the polygon
            [2.2, 1.0, 0.0],  # 0.2 m off its edge: within a 0.25 m body radius
            [2.3, 1.0, 0.0],  # 0.3 m off: clear
            [2.2, 2.2, 0.0],  # off the corner by 0.28 m: clear
            [1.0, 1.0, 3.5],  # above the prism
            [1.0, 1.0, -1.5],  # below, but the body (1.8 m) reaches into it
            [6.2, 5.5, 0.5],  # beside the box within the radius
            [5.5, 5.5, 1.2],  # on top of the box
        ]
    )
    touched = closed_mask(points, np.zeros(len(points)), closures, radius_m=0.25, height_m=1.8)
    assert touched.tolist() == [True, True, False, False, False, True, True, False]
    assert not closed_mask(points, np.zeros(len(points)), (), radius_m=0.25, height_m=1.8).any()
    # a square footprint grows the reach by its half side
    assert closed_mask(points[2:3], np.array([0.1]), closures, radius_m=0.25, height_m=1.8).tolist() == [True]


def test_tables_without_portals_answer_from_the_search_on_the_layer() -> None:
    walkable = np.zeros((cells(6.0), cells(1.2)), bool)
    walkable[1:-1, 1:-1] = True
    router = Router(grid_graph([Layer(walkable, np.zeros(walkable.shape), 0, NODE_FLOOR)]))
    router.prepare((PERSON,))
    tables = router.portal_tables(PERSON)
    assert tables is not None and len(tables.portals) == 0
    route = router.route(np.array([0.6, 0.6, 0.0]), np.array([5.4, 0.6, 0.0]), PERSON)
    assert route.length_m == pytest.approx(4.8, abs=1e-6)
    assert len(route.xyz) == 2 and math.isclose(route.xyz[0, 1], 0.6)


def test_sight_lines_refuse_a_layer_the_graph_does_not_have() -> None:
    # the compiled kernels read rasters without bounds checks: a bad layer id must not reach them
    router = Router(grid_graph(two_storeys()))
    line = np.array([[1.0, 1.0, 0.0]]), np.array([[2.0, 1.0, 0.0]])
    assert np.isfinite(router._sight.sight_lines(0, *line, PERSON, ())).all()
    for layer in (-1, 3):
        with pytest.raises(ValueError, match="no layer"):
            router._sight.sight_lines(layer, *line, PERSON, ())
        with pytest.raises(ValueError, match="no layer"):
            router._sight.first_in_sight(layer, line[0], line[1][0], PERSON, ())


def test_kernels_compile_without_a_disk_cache_where_numba_has_no_cache_location() -> None:
    # code numba cannot locate a cache for (here: no source file; in production a read-only install run by
    # a user without a writable home) makes njit(cache=True) refuse the function at decoration
    import numba

    from app.routing.jit import compiled

    namespace: dict[str, object] = {}
    exec("def add_one(x):\n    return x + 1\n", namespace)
    with pytest.raises(RuntimeError, match="no locator"):
        numba.njit(cache=True)(namespace["add_one"])
    assert compiled(namespace["add_one"])(41) == 42  # type: ignore[type-var]

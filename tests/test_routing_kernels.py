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

from app.frame import cells_containing
from app.graph.types import NODE_FLOOR
from app.profiles import ActorProfile
from app.routing import BoxClosure, PolygonClosure, Router, closed_mask
from app.routing.closures import closure_arrays
from app.routing.kernels import line_clearance, surface_z
from app.routing.sight import Stack
from app.routing.smoothing import drop_collinear, pull_string, tighten
from app.routing.snapping import BUCKET_M, NodeGrid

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


def indexed_layer(origin_xy: np.ndarray, cell_m: float, shape: tuple[int, int]) -> Stack:
    """One layer where the body fits everywhere and clearance and surface height are each cell's raveled
    index (``i * ny + j``), so a kernel's answer names the cell it looked up."""
    index = np.arange(shape[0] * shape[1], dtype=np.float64)
    return Stack(
        fit=np.ones(len(index), bool),
        surface_z_m=index,
        clearance_m=index,
        fit_clearance_m=index,
        offset=np.zeros(1, np.int64),
        shape=np.array([shape], np.int64),
        origin_xy_m=np.array([origin_xy], np.float64),
        cell_m=np.array([cell_m]),
    )


@settings(max_examples=examples(200), deadline=None)
@given(
    origin=st.tuples(st.floats(-100, 100), st.floats(-100, 100)),
    cell_m=st.floats(0.01, 1.0),
    shape=st.tuples(st.integers(1, 30), st.integers(1, 30)),
    offset_cells=st.tuples(st.floats(-2, 32), st.floats(-2, 32)),
    on_a_line=st.booleans(),
)
def test_kernels_look_up_the_cell_the_frame_says_contains_the_point(
    origin: tuple[float, float],
    cell_m: float,
    shape: tuple[int, int],
    offset_cells: tuple[float, float],
    on_a_line: bool,
) -> None:
    # the kernels' inline floor is app.frame.cells_containing; points on the grid lines test the boundaries
    cells_off = np.floor(offset_cells) if on_a_line else np.array(offset_cells)
    xy = np.array(origin) + cells_off * cell_m
    rasters = indexed_layer(np.array(origin), cell_m, shape).arrays
    i, j = cells_containing(xy, np.array(origin), cell_m)
    inside = 0 <= i < shape[0] and 0 <= j < shape[1]
    expected = float(i * shape[1] + j) if inside else None
    found_z = surface_z(rasters, 0, xy[0], xy[1], -1.0)
    no_closures = closure_arrays(())
    found_clearance = line_clearance(rasters, 0, xy[0], xy[1], xy[0], xy[1], 1.0, 0.0, 1.0, no_closures)
    if expected is None:
        assert found_z == -1.0 and math.isnan(found_clearance)
    else:
        assert found_z == expected and found_clearance == expected


def test_node_grid_buckets_by_the_frames_rule_on_the_bucket_lines() -> None:
    # nodes and query points on the buckets' edges: the compiled query's buckets (an inline
    # app.frame.cells_containing) must be the ones NodeGrid.of put the nodes in
    steps = np.arange(0, 9) * BUCKET_M / 2
    xy = np.array(np.meshgrid(steps, steps)).reshape(2, -1).T
    xyz = np.column_stack([xy, np.zeros(len(xy))])
    size = np.full(len(xyz), 1 / 32)  # exact in float32, as graphs store it
    grid = NodeGrid.of(xyz, size.astype(np.float32))
    reach_m = 1 / 64 + 0.1  # half a footprint and the tolerance: the query's reach ends on bucket lines
    near = np.concatenate([steps, steps - reach_m, steps + reach_m, steps + 0.005])
    for point_xy in np.array(np.meshgrid(near, near)).reshape(2, -1).T:
        point = np.array([*point_xy, 0.5])
        assert grid.node_under(point, 0.1, 0.3, 2.5) == node_under_by_brute_force(
            xyz, size / 2, point, 0.1, 0.3, 2.5
        )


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

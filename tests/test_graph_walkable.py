"""Standable cells, headroom and clearance: one behaviour per test, brute-force references."""

from __future__ import annotations

import numpy as np
from graph_scenes import LEAF_M, scene
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from hypothesis_profiles import examples

from app.config import GraphConfig
from app.constants import LeafClass
from app.graph.clearance import clearance_m, passage_middles
from app.graph.cut import cut_blocks, cut_row, empty_boxes, floor_layer
from app.graph.holes import drop_specks
from app.graph.walkable import drop_pockets, fill_obstacle_holes, leaf_columns, tolerate_holes

CFG = GraphConfig()


def brute_clearance(free: np.ndarray, obstacles_xy: np.ndarray) -> np.ndarray:
    """Distance [cells] from each free cell centre to the nearest obstacle point (cell units)."""
    centres = np.argwhere(np.ones(free.shape, bool)).astype(float)
    d = np.hypot(*(centres[:, None, :] - obstacles_xy[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    return np.where(free.ravel(), d, 0.0).reshape(free.shape)


def border_and_blocked(free: np.ndarray) -> np.ndarray:
    """Centres of the non-free cells and of the ring of cells just outside the raster."""
    padded = np.pad(free, 1, constant_values=False)
    return np.argwhere(~padded).astype(float) - 1.0


@settings(max_examples=examples(40), deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 9), st.integers(1, 9)), elements=st.booleans()))
def test_clearance_equals_brute_force_distance_to_blocked_cell_centres(free):
    expected = brute_clearance(free, border_and_blocked(free)) * LEAF_M
    np.testing.assert_allclose(clearance_m(free, cell_m=LEAF_M), expected, atol=1e-6)


@settings(max_examples=examples(40), deadline=None)
@given(arrays(bool, (7, 6), elements=st.booleans()), st.integers(0, 2**31))
def test_clearance_to_obstacle_faces_is_bounded_by_brute_force(free, seed):
    offset = np.random.default_rng(seed).uniform(-0.5, 0.5, free.shape + (2,))
    blocked = np.argwhere(~free)
    points = np.concatenate(
        [blocked + offset[blocked[:, 0], blocked[:, 1]], border_and_blocked(np.ones_like(free))]
    )
    got = clearance_m(free, cell_m=1.0, obstacle_offset=offset)
    nearest = brute_clearance(free, points)
    assert (got >= nearest - 1e-6).all()  # never closer than the true nearest face
    assert (got <= brute_clearance(free, border_and_blocked(free)) + np.sqrt(0.5) + 1e-6).all()


def test_scan_holes_are_tolerated_but_edges_do_not_grow():
    floor = np.zeros((20, 20), bool)
    floor[:, :10] = True
    floor[5, 5] = floor[6, 5] = False  # a two-leaf gap in the scan
    supported = tolerate_holes(floor, window_cells=5, fraction=CFG.support_fraction)
    assert supported[5, 5] and supported[6, 5]
    assert supported[:, 9].all() and not supported[:, 10:].any()


def test_gaps_in_a_table_top_are_filled_but_room_corners_stay_open():
    headroom = np.full((12, 12), 2.5, np.float32)
    headroom[:, 0] = 0.0
    headroom[0, :] = 0.0  # two walls meeting in a corner
    headroom[5:9, 5:9] = 0.7
    headroom[6, 6] = 2.5  # a gap in the table top
    filled = fill_obstacle_holes(headroom)
    assert filled[6, 6] == np.float32(0.7)
    assert filled[1, 1] == 2.5 and filled[4, 6] == 2.5 and (filled[1:, 1] == 2.5).all()


def test_small_pockets_are_dropped():
    cells = np.zeros((10, 10), bool)
    cells[:, :6] = True
    cells[2, 8] = cells[3, 8] = True
    kept = drop_pockets(cells, min_cells=5)
    assert kept[:, :6].all() and not kept[:, 6:].any()


def test_passage_middles_mark_the_middle_of_a_door_only():
    free = np.ones((30, 50), bool)
    free[:, 25] = False
    free[12:21, 25] = True  # a 9-cell door in a wall along x
    middles = passage_middles(free, max_width_cells=20)
    assert middles[16, 25] and middles[:, 25].sum() == 1
    assert middles.sum() == 1  # rooms are wider than the threshold


def test_floor_layer_supports_the_floor_and_measures_headroom_under_a_beam():
    octree, leaf_class = scene(
        [
            ((0, 0, -0.05), (2, 2, 0), LeafClass.FLOOR),
            ((0.5, 0, 1.2), (1.0, 2, 1.3), LeafClass.OBSTACLE),
            ((0, 0, 2.6), (2, 2, 2.7), LeafClass.CEILING),
        ],
        depth=7,
    )
    layer = floor_layer(
        leaf_columns(octree.frame, octree.full, leaf_class), storey=0, floor_z_m=0.0, block_cells=32, cfg=CFG
    )
    assert layer is not None
    ij = ((np.array([[0.75, 1.0], [1.5, 1.0], [2.5, 1.0]]) - octree.frame.origin[:2]) / LEAF_M).astype(int)
    ij -= np.array(layer.origin_cell)
    headroom = layer.headroom_m[ij[:, 0], ij[:, 1]]
    assert abs(headroom[0] - 1.2) <= LEAF_M and abs(headroom[1] - 2.5) < 1e-6
    assert layer.supported[ij[0, 0], ij[0, 1]] and layer.supported[ij[1, 0], ij[1, 1]]
    assert not layer.supported[ij[2, 0], ij[2, 1]]  # beyond the slab


def test_cut_is_the_first_row_divisible_by_eight_above_the_body_bottom_and_tiles_the_window():
    octree, leaf_class = scene([((0, 0, -0.05), (3, 3, 0), LeafClass.FLOOR)], depth=7)
    k = cut_row(0.0, octree.frame, body_bottom_m=0.1, multiple=8)
    assert (
        k % 8 == 0 and (k - 8) * LEAF_M + octree.frame.origin[2] < 0.1 <= k * LEAF_M + octree.frame.origin[2]
    )
    corner, size = cut_blocks(empty_boxes(octree.empty, octree.frame.depth), k, (0, 0), (64, 64), 32)
    covered = np.zeros((64, 64), int)
    for (i, j), s in zip(corner.tolist(), size.tolist(), strict=True):
        covered[i : i + s, j : j + s] += 1
    assert (covered == 1).all()  # nothing is full at the cut: one tiling


def test_cut_row_reaches_for_larger_empty_leaves():
    from app.octree.types import OctreeFrame

    frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=0.05, depth=8)
    assert cut_row(1.0, frame, body_bottom_m=0.1, multiple=8) == 24
    k = cut_row(1.0, frame, body_bottom_m=0.1, multiple=8, max_multiple=32)
    assert k == 32 and k * 0.05 >= 1.1  # divisible by 32, still above the body's lowest height


def test_columns_under_a_wall_do_not_count_against_the_sparse_floor_of_a_door_opening():
    # a 4-cell thick wall across x = 10..13 with a 24-cell door in y = 8..31: the door's floor and the floor
    # along the wall are scanned through the opening only (every other column)
    has_surface = np.ones((24, 40), bool)
    has_surface[10:14, :] = False
    has_surface[10:14, 8:32] = (np.arange(24) % 2 == 0)[None, :]
    has_surface[6:10, ::2] = has_surface[14:18, ::2] = False
    wall = np.zeros((24, 40), bool)
    wall[10:14, :8] = wall[10:14, 32:] = True
    plain = tolerate_holes(has_surface, window_cells=9, fraction=0.5)
    aware = tolerate_holes(has_surface, window_cells=9, fraction=0.5, blocked=wall)
    assert not plain[10:14, 8:32].all()  # the door would shrink at its jambs
    assert aware[10:14, 8:32].all()


def _sparse_floor(z_m: float, x: tuple[float, float], y: tuple[float, float], keep: float, seed: int):
    """Floor boxes of single cells, ``keep`` of them scanned (a floor grazed far from the scanner)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(round(x[0] / LEAF_M), round(x[1] / LEAF_M)),
                       np.arange(round(y[0] / LEAF_M), round(y[1] / LEAF_M)), indexing="ij")
    cells = np.column_stack([i.ravel(), j.ravel()])[rng.random(i.size) < keep]
    return [((a * LEAF_M + 0.01, b * LEAF_M + 0.01, z_m - 0.01), (a * LEAF_M + 0.04, b * LEAF_M + 0.04, z_m),
             LeafClass.FLOOR) for a, b in cells]


def test_holes_of_a_sparse_floor_close_under_a_roof_but_not_across_a_wall_or_beyond_the_roof():
    boxes = _sparse_floor(0.0, (0, 4), (0, 3), 0.3, seed=1) + [
        ((0, 0, 2.6), (3, 3, 2.65), LeafClass.CEILING),  # x > 3 m lies outside, under no roof
        ((1.5, 0, 0.0), (1.6, 1.5, 2.6), LeafClass.WALL),
    ]
    octree, leaf_class = scene(boxes, depth=7)
    layer = floor_layer(
        leaf_columns(octree.frame, octree.full, leaf_class), storey=0, floor_z_m=0.0, block_cells=32, cfg=CFG
    )
    assert layer is not None

    def cells(x0, x1, y0, y1):
        lo = np.floor((np.array([x0, y0]) - octree.frame.origin[:2]) / LEAF_M).astype(int) - layer.origin_cell
        hi = np.floor((np.array([x1, y1]) - octree.frame.origin[:2]) / LEAF_M).astype(int) - layer.origin_cell
        return layer.standable(CFG.min_headroom_m)[lo[0] : hi[0], lo[1] : hi[1]]

    assert cells(0.2, 1.4, 0.2, 2.8).mean() > 0.95 and cells(1.7, 2.8, 0.2, 2.8).mean() > 0.95
    assert not cells(1.52, 1.58, 0.1, 1.4).any()  # the wall
    # no roof within half the hole window (0.5 m): only the window rule's support
    assert cells(3.55, 3.95, 0.2, 2.8).mean() < 0.6


def test_a_void_in_an_upper_floor_stays_open_while_its_scan_holes_close():
    upper = [b for b in _sparse_floor(3.0, (0, 3), (0, 3), 0.6, seed=2)
             if not (1.0 <= b[0][0] < 2.0 and 1.0 <= b[0][1] < 2.0)]
    slab = [((x0, y0, 2.75), (x1, y1, 2.8), LeafClass.CEILING)
            for x0, y0, x1, y1 in ((0, 0, 3, 1), (0, 2, 3, 3), (0, 1, 1, 2), (2, 1, 3, 2))]
    boxes = [((0, 0, -0.05), (3, 3, 0.0), LeafClass.FLOOR), *slab, *upper,
             ((0, 0, 5.6), (3, 3, 5.65), LeafClass.CEILING)]
    octree, leaf_class = scene(boxes, depth=8)
    layer = floor_layer(
        leaf_columns(octree.frame, octree.full, leaf_class), storey=1, floor_z_m=3.0, block_cells=32, cfg=CFG
    )
    assert layer is not None
    standable = layer.standable(CFG.min_headroom_m)

    def at(x, y):
        ij = np.floor((np.array([x, y]) - octree.frame.origin[:2]) / LEAF_M).astype(int) - layer.origin_cell
        return standable[ij[0], ij[1]]

    # the stairwell, where the floor below is seen through it and no slab; its edge has floor leaves enough
    # in the window to be closed otherwise
    assert not at(1.5, 1.5) and not at(1.1, 1.5) and not at(1.5, 1.9)
    assert np.mean([at(x, y) for x in (0.3, 0.6, 2.4, 2.7) for y in (0.3, 0.6, 2.4, 2.7)]) > 0.95


def test_a_single_blocked_leaf_in_the_open_is_dropped_but_not_beside_a_wall():
    head = np.full((8, 8), 2.5, np.float32)
    head[3, 3] = 0.2  # stray points in the open
    head[:, 6] = 0.0  # a wall
    head[4, 5] = 0.2  # the same beside the wall
    supported = np.ones((8, 8), bool)
    supported[5, 2] = False  # a hole in the scan amid open floor
    got_head, got_supported = drop_specks(head, supported, CFG.min_headroom_m)
    assert got_head[3, 3] == 2.5 and got_supported[5, 2]
    assert got_head[4, 5] == np.float32(0.2) and (got_head[:, 6] == 0).all()


def test_a_floor_scanned_in_sweeps_closes_between_them_but_not_outside_the_wall():
    # a hand-held scanner far away sweeps the floor in lines 0.6 m apart: 5 % of the 1 m window's cells hold
    # floor leaves, too few for the share rule, but every gap lies between two sweeps
    sweeps = [((0.0, y, -0.01), (3.0, y + 0.04, 0.0), LeafClass.FLOOR) for y in np.arange(0.05, 3.0, 0.6)]
    outside = [((3.3, y, -0.01), (3.34, y + 0.04, 0.0), LeafClass.FLOOR) for y in (0.5, 2.0)]
    boxes = sweeps + outside + [
        ((0, 0, 2.6), (3.6, 3.0, 2.65), LeafClass.CEILING),
        ((3.0, 0, 0.0), (3.1, 3.0, 2.6), LeafClass.WALL),
    ]
    octree, leaf_class = scene(boxes, depth=7)
    layer = floor_layer(
        leaf_columns(octree.frame, octree.full, leaf_class), storey=0, floor_z_m=0.0, block_cells=32, cfg=CFG
    )
    assert layer is not None
    standable = layer.standable(CFG.min_headroom_m)

    def share(x0, x1, y0, y1):
        lo = np.floor((np.array([x0, y0]) - octree.frame.origin[:2]) / LEAF_M).astype(int) - layer.origin_cell
        hi = np.floor((np.array([x1, y1]) - octree.frame.origin[:2]) / LEAF_M).astype(int) - layer.origin_cell
        return standable[lo[0] : hi[0], lo[1] : hi[1]].mean()

    assert share(0.2, 2.8, 0.1, 2.4) > 0.95
    assert share(3.15, 3.6, 0.1, 2.9) < 0.2  # beyond the wall the two scraps bound no gap along x

"""Floor nodes as squares over the standable cells: an exact tiling, uniform nodes, few nodes along walls."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples
from scipy import ndimage

from app.config import GraphConfig
from app.graph.clearance import clearance_m, narrow_lines
from app.graph.cover import floor_nodes

CFG = GraphConfig()
CELL_M = 0.05
NO_CUT = (np.zeros((0, 2), np.int64), np.zeros(0, np.int64))


def cover_raster(nodes, shape: tuple[int, int]) -> np.ndarray:
    """How many nodes cover each cell."""
    count = np.zeros(shape, int)
    for (i, j), side in zip(nodes.corner.tolist(), nodes.size.tolist(), strict=True):
        count[i : i + side, j : j + side] += 1
    return count


@st.composite
def floors(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A floor with random box obstacles and a patch of lower headroom."""
    nx, ny = draw(st.integers(8, 40)), draw(st.integers(8, 40))
    standable = np.ones((nx, ny), bool)
    for _ in range(draw(st.integers(0, 5))):
        i, j = draw(st.integers(0, nx - 1)), draw(st.integers(0, ny - 1))
        standable[i : i + draw(st.integers(1, 8)), j : j + draw(st.integers(1, 8))] = False
    headroom = np.full((nx, ny), 2.5, np.float32)
    i, j = draw(st.integers(0, nx - 1)), draw(st.integers(0, ny - 1))
    headroom[i : i + 6, j : j + 6] = draw(st.sampled_from([2.45, 2.1, 1.5]))
    return standable, clearance_m(standable, cell_m=CELL_M), np.where(standable, headroom, 0)


@settings(max_examples=examples(60), deadline=None)
@given(floors(), st.floats(0.0, 0.3))
def test_nodes_tile_the_standable_cells_and_are_uniform(floor, tolerance_m):
    standable, clearance, headroom = floor
    cfg = dataclasses.replace(CFG, clearance_tolerance_m=tolerance_m)
    passage = narrow_lines(standable, cell_m=CELL_M, below_m=0.66, tolerance_m=tolerance_m)
    nodes = floor_nodes(*NO_CUT, standable, clearance, headroom, passage, cfg)
    np.testing.assert_array_equal(cover_raster(nodes, standable.shape), standable.astype(int))
    for (i, j), side, c, h in zip(
        nodes.corner.tolist(), nodes.size.tolist(), nodes.clearance_m, nodes.headroom_m, strict=True
    ):
        cells = np.s_[i : i + side, j : j + side]
        assert c == clearance[cells].min() and h == headroom[cells].min()  # conservative minima
        if side == 1 or clearance[cells].max() < cfg.min_actor_half_width_m:
            continue  # a single cell, or no actor fits anywhere in it
        assert headroom[cells].max() - h <= cfg.headroom_tolerance_m + 1e-6
        if c < cfg.clearance_cap_m:
            assert clearance[cells].max() - c <= tolerance_m + 1e-6
            assert c >= clearance[cells][passage[cells]].max(initial=0) - 1e-4  # the line's full clearance


def test_uniform_cut_leaves_stay_nodes():
    standable = np.ones((64, 64), bool)
    clear = np.full((64, 64), 1.0, np.float32)
    head = np.full((64, 64), 2.5, np.float32)
    corner = np.array([[0, 0], [32, 0], [0, 32], [32, 32]], np.int64)
    nodes = floor_nodes(corner, np.full(4, 32), standable, clear, head, np.zeros((64, 64), bool), CFG)
    assert sorted(map(tuple, nodes.corner.tolist())) == sorted(map(tuple, corner.tolist()))


def test_a_corridor_off_the_octree_grid_gets_few_nodes():
    # a 1.55 m wide corridor whose walls are not on any power-of-two boundary: quadrants would meet the
    # walls and split down to single cells along both of them
    standable = np.zeros((200, 40), bool)
    standable[:, 3:34] = True
    clear = clearance_m(standable, cell_m=CELL_M)
    head = np.where(standable, 2.5, 0).astype(np.float32)
    passage = narrow_lines(standable, cell_m=CELL_M, below_m=0.66, tolerance_m=CFG.clearance_tolerance_m)
    nodes = floor_nodes(*NO_CUT, standable, clear, head, passage, CFG)
    assert len(nodes.size) * 8 <= standable.sum()
    assert (nodes.size == 1).sum() * 40 <= standable.sum()


def test_ridges_that_reach_no_passage_are_not_lines():
    # a wall face with one-cell bumps every 6 cells: short runs between the bumps are no passages
    free = np.ones((60, 60), bool)
    free[:, 0] = False
    free[::6, 1] = False
    lines = narrow_lines(free, cell_m=CELL_M, below_m=0.66, tolerance_m=CFG.clearance_tolerance_m)
    assert not lines.any()
    door = free.copy()
    door[:, 40] = False
    door[20:30, 40] = True  # a 0.5 m door in a wall 2 m from the bumpy one
    lines = narrow_lines(door, cell_m=CELL_M, below_m=0.66, tolerance_m=CFG.clearance_tolerance_m)
    assert lines[24:26, 40].all() and not lines[:, :20].any()  # the door and its approach only
    _, n = ndimage.label(lines, structure=np.ones((3, 3), bool))
    assert n == 1

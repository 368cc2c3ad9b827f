"""Octree frame, full leaves (counts, sums, point index, denoising) and maximal empty leaves."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.config import OctreeConfig
from app.errors import InvalidConfig, InvalidPointCloud
from app.octree import build_full_leaves, build_octree, empty_leaves, frame_for
from app.octree.morton import decode, deepest_range, encode, node_bounds
from app.octree.types import OctreeFrame


def random_cloud(seed: int, n: int, side_m: float) -> np.ndarray:
    """Points clustered on a few planes plus scatter, so the octree has leaves of many levels."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, side_m, (n, 3))
    planes = rng.integers(0, 3, n // 2)
    pts[np.arange(n // 2), planes] = rng.choice([0.1, 0.5, 0.9], n // 2) * side_m
    return pts


def test_frame_depth_is_smallest_cube_holding_the_extent():
    frame = frame_for(np.array([1.0, 2.0, 3.0]), np.array([4.0, 2.5, 3.1]), leaf_size_m=0.5, max_depth=21)
    assert frame.depth == 3 and frame.root_side_m == 4.0
    np.testing.assert_array_equal(frame.origin, [1.0, 2.0, 3.0])
    exact = frame_for(np.zeros(3), np.full(3, 4.0), leaf_size_m=0.5, max_depth=21)
    assert exact.depth == 3


def test_frame_rejects_too_deep_and_bad_bounds():
    with pytest.raises(InvalidPointCloud, match="depth"):
        frame_for(np.zeros(3), np.full(3, 100.0), leaf_size_m=0.05, max_depth=8)
    with pytest.raises(InvalidPointCloud):
        frame_for(np.zeros(3), np.array([1.0, np.nan, 1.0]), leaf_size_m=0.05, max_depth=21)
    with pytest.raises(InvalidConfig):
        frame_for(np.zeros(3), np.ones(3), leaf_size_m=0.0, max_depth=21)


def test_point_on_max_boundary_goes_into_last_cell():
    frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=1.0, depth=2)
    full, point_leaf = build_full_leaves(np.array([[4.0, 4.0, 4.0], [0.0, 0.0, 0.0]]), frame,
                                         min_points_per_leaf=1)
    assert full.ijk.tolist() == [[0, 0, 0], [3, 3, 3]]
    assert point_leaf.tolist() == [1, 0]


def test_full_leaves_match_a_per_cell_reference():
    frame = OctreeFrame(origin=np.array([-1.0, 0.0, 2.0]), leaf_size_m=0.25, depth=3)
    pts = random_cloud(1, 300, 2.0) + frame.origin
    full, point_leaf = build_full_leaves(pts, frame, min_points_per_leaf=1)
    cells = np.floor((pts - frame.origin) / 0.25).astype(int)
    expected = {}
    for p, c in zip(pts - frame.origin, map(tuple, cells), strict=True):
        expected.setdefault(c, []).append(p)
    assert len(full) == len(expected)
    assert np.all(np.diff(full.codes) > 0)
    for leaf, ijk in enumerate(full.ijk.tolist()):
        members = np.array(expected[tuple(ijk)])
        assert full.counts[leaf] == len(members)
        np.testing.assert_allclose(full.sum_xyz[leaf], members.sum(axis=0))
        outer = members[:, :, None] * members[:, None, :]
        np.testing.assert_allclose(full.sum_outer[leaf], outer.sum(axis=0)[np.triu_indices(3)])
    np.testing.assert_array_equal(full.ijk[point_leaf], cells)
    np.testing.assert_array_equal(full.codes, encode(full.ijk))


def test_denoising_drops_sparse_leaves_and_their_points():
    frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=1.0, depth=2)
    pts = np.array([[0.5, 0.5, 0.5]] * 3 + [[3.5, 0.5, 0.5]] * 2 + [[0.5, 3.5, 3.5]])
    full, point_leaf = build_full_leaves(pts, frame, min_points_per_leaf=2)
    assert full.ijk.tolist() == [[0, 0, 0], [3, 0, 0]]
    assert full.counts.tolist() == [3, 2]
    assert point_leaf.tolist() == [0, 0, 0, 1, 1, -1]
    np.testing.assert_allclose(full.sum_xyz[1], [7.0, 1.0, 1.0])


def test_non_finite_points_are_rejected():
    frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=1.0, depth=2)
    with pytest.raises(InvalidPointCloud, match="NaN"):
        build_full_leaves(np.array([[0.0, np.nan, 0.0]]), frame, min_points_per_leaf=1)
    with pytest.raises(InvalidPointCloud):
        build_octree(np.zeros((0, 3)), OctreeConfig())


def test_points_outside_the_frame_are_rejected():
    frame = OctreeFrame(origin=np.zeros(3), leaf_size_m=1.0, depth=2)
    with pytest.raises(InvalidPointCloud, match="outside"):
        build_full_leaves(np.array([[0.5, 4.5, 0.5]]), frame, min_points_per_leaf=1)
    with pytest.raises(InvalidPointCloud, match="outside"):
        build_full_leaves(np.array([[0.5, 0.5, -0.1]]), frame, min_points_per_leaf=1)


def test_no_full_leaves_leave_the_root_cube_empty():
    empty = empty_leaves(np.zeros(0, dtype=np.int64), depth=4)
    assert empty.codes.tolist() == [0] and empty.levels.tolist() == [0]


def assert_tiles_root_cube(octree) -> None:
    """Full and empty leaves cover the root cube exactly once (integer ranges of deepest-level codes)."""
    depth = octree.frame.depth
    codes = np.concatenate([octree.full.codes, octree.empty.codes])
    levels = np.concatenate([np.full(len(octree.full), depth), octree.empty.levels])
    start, stop = deepest_range(codes, levels, depth)
    assert int((stop - start).sum()) == 8**depth  # volumes sum to the root cube
    order = np.argsort(start)
    assert start[order][0] == 0 and stop[order][-1] == 8**depth
    np.testing.assert_array_equal(start[order][1:], stop[order][:-1])  # no overlap, no gap
    # Maximality: no eight sibling empty leaves that could merge into their parent.
    empty = octree.empty
    keys = (empty.codes >> 3) * 32 + empty.levels
    _, sibling_counts = np.unique(keys[empty.levels > 0], return_counts=True)
    assert np.all(sibling_counts < 8)


@settings(max_examples=examples(25), deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 400), st.integers(1, 3))
def test_full_and_empty_tile_the_root_cube_and_hold_every_point(seed, n, min_points):
    pts = random_cloud(seed, n, side_m=float(np.random.default_rng(seed).uniform(0.5, 3.0)))
    octree = build_octree(pts, OctreeConfig(leaf_size_m=0.1, min_points_per_leaf=min_points))
    assert 0 <= octree.frame.depth <= 5
    assert_tiles_root_cube(octree)
    kept = octree.point_leaf >= 0
    assert int(octree.full.counts.sum()) == int(kept.sum())
    assert np.all(np.bincount(octree.point_leaf[kept], minlength=len(octree.full)) == octree.full.counts)
    mins, maxs = node_bounds(octree.full.codes, octree.frame.depth, octree.frame)
    leaf = octree.point_leaf[kept]
    tolerance = 1e-9
    assert np.all(pts[kept] >= mins[leaf] - tolerance) and np.all(pts[kept] <= maxs[leaf] + tolerance)
    # Points of dropped leaves lie in no full leaf: their cell is not among the full codes.
    dropped_cells = np.clip(np.floor((pts[~kept] - octree.frame.origin) / 0.1), 0, 2**octree.frame.depth - 1)
    assert not np.isin(encode(dropped_cells.astype(np.int64)), octree.full.codes).any()
    np.testing.assert_array_equal(octree.full.ijk, decode(octree.full.codes))

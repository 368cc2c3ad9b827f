"""Face neighbours across levels against a brute-force box-contact reference."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.config import OctreeConfig
from app.octree import build_octree
from app.octree.morton import decode
from app.octree.neighbours import FACE_DIRECTIONS, concatenated_leaves, face_neighbours, full_face_neighbours


def integer_boxes(codes: np.ndarray, levels: np.ndarray, depth: int) -> tuple[np.ndarray, np.ndarray]:
    size = (2 ** (depth - levels.astype(np.int64)))[:, None]
    mins = decode(codes).astype(np.int64) * size
    return mins, mins + size


def brute_force_contacts(codes, levels, depth) -> set[tuple[int, int, int]]:
    """(src, dst, direction) for every pair of boxes sharing a face patch of positive area."""
    mins, maxs = integer_boxes(codes, levels, depth)
    edges = set()
    for direction, (axis, sign) in enumerate(FACE_DIRECTIONS):
        others = [a for a in range(3) if a != axis]
        if sign > 0:
            plane_hit = maxs[:, None, axis] == mins[None, :, axis]
        else:
            plane_hit = mins[:, None, axis] == maxs[None, :, axis]
        overlap = np.ones_like(plane_hit)
        for a in others:
            overlap &= (np.minimum(maxs[:, None, a], maxs[None, :, a])
                        > np.maximum(mins[:, None, a], mins[None, :, a]))
        for src, dst in zip(*np.nonzero(plane_hit & overlap), strict=True):
            edges.add((int(src), int(dst), direction))
    return edges


def random_octree(seed: int, n_points: int, min_points: int):
    rng = np.random.default_rng(seed)
    side_m = rng.uniform(0.3, 1.2)  # depth 3..5 at 5 cm leaves
    pts = rng.uniform(0, side_m, (n_points, 3))
    if seed % 2:  # a wall-like cluster makes deep and shallow leaves meet
        pts[: n_points // 2, rng.integers(0, 3)] = rng.uniform(0, side_m)
    return build_octree(pts, OctreeConfig(leaf_size_m=0.05, min_points_per_leaf=min_points))


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 120), st.integers(1, 2))
def test_face_neighbours_equal_brute_force_on_full_and_empty_leaves(seed, n_points, min_points):
    octree = random_octree(seed, n_points, min_points)
    codes, levels = concatenated_leaves(octree)
    edges = face_neighbours(codes, levels, octree.frame.depth)
    found = list(zip(edges.src.tolist(), edges.dst.tolist(), edges.direction.tolist(), strict=True))
    assert len(found) == len(set(found))
    assert set(found) == brute_force_contacts(codes, levels, octree.frame.depth)
    assert np.all(np.diff(edges.src) >= 0)


@settings(max_examples=examples(10), deadline=None)
@given(st.integers(0, 100_000))
def test_face_neighbours_of_a_subset_of_leaves(seed):
    """Leaves that do not tile the cube (here: only the empty ones) still give exact contacts."""
    octree = random_octree(seed, 60, 1)
    codes, levels = octree.empty.codes, octree.empty.levels
    edges = face_neighbours(codes, levels, octree.frame.depth)
    found = set(zip(edges.src.tolist(), edges.dst.tolist(), edges.direction.tolist(), strict=True))
    assert found == brute_force_contacts(codes, levels, octree.frame.depth)


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 200), st.sampled_from([0, 10**9]))
def test_full_face_neighbours_equal_brute_force(seed, n_points, dense_max_cells):
    """Both lookups (sorted-code search and dense grid) against pairwise face contact."""
    octree = random_octree(seed, n_points, 1)
    codes = octree.full.codes
    neighbours = full_face_neighbours(codes, dense_max_cells=dense_max_cells)
    expected = np.full((codes.size, 6), -1)
    for src, dst, direction in brute_force_contacts(codes, np.full(codes.size, octree.frame.depth),
                                                    octree.frame.depth):
        expected[src, direction] = dst
    np.testing.assert_array_equal(neighbours, expected)


def test_root_cube_alone_has_no_neighbours():
    edges = face_neighbours(np.array([0]), np.array([0]), depth=3)
    assert len(edges) == 0


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 100_000), st.integers(20, 400), st.integers(3, 7))
def test_dense_lookup_in_slabs_equals_the_sorted_code_search(seed, n_points, slab_planes):
    """A box larger than the grid budget is looked up a few x-planes at a time, with the same result."""
    codes = random_octree(seed, n_points, 1).full.codes
    cells = decode(codes).astype(np.int64)
    extent = cells.max(axis=0) - cells.min(axis=0) + 3  # the lookup's box with its one-cell margins
    budget = slab_planes * int(extent[1] * extent[2])
    np.testing.assert_array_equal(
        full_face_neighbours(codes, dense_max_cells=budget), full_face_neighbours(codes, dense_max_cells=0)
    )

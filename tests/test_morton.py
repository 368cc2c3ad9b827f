"""Morton locational codes: round trips, digit convention, parent/child relations, bounds checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from hypothesis_profiles import examples

from app.errors import InvalidPointCloud
from app.octree.morton import (
    cell_centres,
    children,
    decode,
    deepest_range,
    encode,
    encode_checked,
    node_bounds,
    parent,
    step,
)
from app.octree.types import OctreeFrame

MAX_COORD = 2**21 - 1
ijk_arrays = arrays(np.int64, st.tuples(st.integers(1, 40), st.just(3)), elements=st.integers(0, MAX_COORD))


def naive_encode(i: int, j: int, k: int, level: int) -> int:
    """Octant digits x + 2y + 4z, most significant level first (thesis Fig. 3.21)."""
    code = 0
    for bit in range(level - 1, -1, -1):
        digit = ((i >> bit) & 1) + 2 * ((j >> bit) & 1) + 4 * ((k >> bit) & 1)
        code = code * 8 + digit
    return code


@given(ijk_arrays)
def test_decode_inverts_encode(ijk):
    np.testing.assert_array_equal(decode(encode(ijk)), ijk)


@given(ijk_arrays)
def test_encode_matches_digit_by_digit_reference(ijk):
    expected = [naive_encode(i, j, k, 21) for i, j, k in ijk.tolist()]
    assert encode(ijk).tolist() == expected


@given(arrays(np.int64, st.integers(1, 40), elements=st.integers(0, 2**63 - 1)))
def test_encode_inverts_decode(codes):
    np.testing.assert_array_equal(encode(decode(codes)), codes)


def test_upper_octant_digits_are_four_and_above():
    codes = encode(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 1, 1]]))
    assert codes.tolist() == [0, 1, 2, 3, 4, 7]


@given(ijk_arrays, st.integers(1, 21))
def test_parent_halves_the_coordinates(ijk, level):
    ijk = ijk % (2**level)
    np.testing.assert_array_equal(decode(parent(encode(ijk), level)), ijk // 2)


@given(ijk_arrays)
def test_children_of_a_node_have_it_as_parent_and_tile_it(ijk):
    ijk = ijk % (2**20)
    codes = encode(ijk)
    kids = children(codes)
    assert kids.shape == (codes.size, 8)
    np.testing.assert_array_equal(parent(kids.ravel(), 21).reshape(-1, 8), np.repeat(codes[:, None], 8, 1))
    offsets = decode(kids.ravel()).reshape(-1, 8, 3) - 2 * ijk[:, None, :]
    np.testing.assert_array_equal(offsets, np.broadcast_to(decode(np.arange(8)), offsets.shape))


def test_root_has_no_parent():
    with pytest.raises(ValueError, match="root"):
        parent(np.array([0, 1]), np.array([0, 1]))


@pytest.mark.parametrize("bad", [[[-1, 0, 0]], [[0, 8, 0]], [[0, 0, 9]]])
def test_encode_checked_rejects_outside_cells(bad):
    with pytest.raises(InvalidPointCloud):
        encode_checked(np.array(bad), depth=3)
    with pytest.raises(ValueError):
        encode_checked(np.array(bad), depth=3)


def test_encode_checked_rejects_bad_depth_and_shape():
    with pytest.raises(InvalidPointCloud):
        encode_checked(np.zeros((1, 3), dtype=int), depth=22)
    with pytest.raises(InvalidPointCloud):
        encode_checked(np.zeros((1, 2), dtype=int), depth=3)
    assert encode_checked(np.array([[7, 7, 7]]), depth=3).tolist() == [511]


@settings(max_examples=examples(50))
@given(ijk_arrays, st.integers(1, 21), st.integers(0, 2), st.sampled_from([-1, 1]))
def test_step_equals_decode_shift_encode(ijk, level, axis, sign):
    ijk = ijk % (2**level)
    moved, inside = step(encode(ijk), level, axis, sign)
    target = ijk.copy()
    target[:, axis] += sign
    expected_inside = (target[:, axis] >= 0) & (target[:, axis] < 2**level)
    np.testing.assert_array_equal(inside, expected_inside)
    np.testing.assert_array_equal(moved[inside], encode(target[expected_inside]))


def test_bounds_and_centres_scale_with_level():
    frame = OctreeFrame(origin=np.array([10.0, 20.0, 30.0]), leaf_size_m=0.5, depth=3)
    code = encode(np.array([[1, 0, 1]]))
    mins, maxs = node_bounds(code, 1, frame)  # level 1: nodes of 2 m
    np.testing.assert_allclose(mins, [[12.0, 20.0, 32.0]])
    np.testing.assert_allclose(maxs, [[14.0, 22.0, 34.0]])
    np.testing.assert_allclose(cell_centres(code, 3, frame), [[10.75, 20.25, 30.75]])


def test_deepest_range_nests_children_in_parent():
    start, stop = deepest_range(np.array([5]), np.array([1]), depth=3)
    kid_start, kid_stop = deepest_range(children(5), np.full(8, 2), depth=3)
    assert (start[0], stop[0]) == (5 * 64, 6 * 64)
    assert kid_start.min() == start[0] and kid_stop.max() == stop[0]
    np.testing.assert_array_equal(kid_start[1:], kid_stop[:-1])

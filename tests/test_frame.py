"""The frame's metre <-> cell conversions against the inline formulas they replaced (property tests)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.frame import (
    OctreeFrame,
    cell_centres,
    cell_corners,
    cell_span,
    cells_centred_in,
    cells_containing,
    cells_covering,
    cells_within,
    count_cells,
    first_line_at_or_above,
    length_in_cells,
    length_of_cells,
    nearest_grid_lines,
    power_of_two_cells_within,
)

leaf_sizes = st.floats(0.005, 1.0, allow_nan=False)
lengths = st.floats(0.0, 50.0, allow_nan=False)
coordinates = st.floats(-500.0, 500.0, allow_nan=False)
origins = st.lists(coordinates, min_size=3, max_size=3).map(np.array)
points = st.lists(st.lists(coordinates, min_size=3, max_size=3), min_size=1, max_size=20).map(np.array)


def frame_of(origin: np.ndarray, leaf: float) -> OctreeFrame:
    return OctreeFrame(origin=origin, leaf_size_m=leaf, depth=16)


@settings(max_examples=examples(300), deadline=None)
@given(points, origins, leaf_sizes)
def test_a_position_maps_to_the_cell_that_contains_it(xyz, origin, leaf):
    frame = frame_of(origin, leaf)
    cells = frame.cells_of(xyz)
    assert np.array_equal(cells, np.floor((xyz - origin) / leaf).astype(np.int64))
    assert cells.dtype == np.int64
    assert np.array_equal(cells_containing(xyz, origin, leaf), cells)
    for z in xyz[:, 2]:
        assert frame.row_of(z) == int(np.floor((z - origin[2]) / leaf))


@settings(max_examples=examples(300), deadline=None)
@given(points, origins, leaf_sizes)
def test_a_cell_maps_back_to_its_centre(xyz, origin, leaf):
    frame = frame_of(origin, leaf)
    ijk = frame.cells_of(xyz)
    assert np.array_equal(frame.centres(ijk), origin + (ijk + 0.5) * leaf)
    assert np.array_equal(frame.centre_z(ijk[:, 2]), origin[2] + (ijk[:, 2] + 0.5) * leaf)
    k0 = int(ijk[:, 2].min())
    rows = np.arange(5)
    assert np.array_equal(frame.centre_z(k0 + rows), origin[2] + (k0 + 0.5 + rows) * leaf)
    for axis in range(3):
        expected = origin[axis] + (ijk[:, axis] + 0.5) * leaf
        assert np.array_equal(frame.centre_along(ijk[:, axis], axis), expected)
    assert np.array_equal(cell_centres(ijk, origin, leaf), frame.centres(ijk))


@settings(max_examples=examples(500), deadline=None)
@given(lengths, leaf_sizes, st.integers(0, 3))
def test_a_length_maps_to_the_nearest_count_of_cells(length, leaf, minimum):
    frame = frame_of(np.zeros(3), leaf)
    assert frame.cells(length) == round(length / leaf)
    assert frame.cells(length, minimum=minimum) == max(minimum, round(length / leaf))
    assert count_cells(length, leaf, minimum=minimum) == frame.cells(length, minimum=minimum)
    # the radius of a disk whose diameter spans the length: half the length, rounded once
    assert frame.cells(length / 2) == int(round(length / leaf / 2))


@settings(max_examples=examples(500), deadline=None)
@given(lengths, leaf_sizes)
def test_the_other_rules_are_the_named_ones(length, leaf):
    frame = frame_of(np.zeros(3), leaf)
    assert frame.cells_covering(length) == int(np.ceil(length / leaf)) == cells_covering(length, leaf)
    assert cells_within(length, leaf) == int(np.floor(length / leaf + 1e-9))
    assert frame.in_cells(length) == length / leaf == length_in_cells(length, leaf)
    assert frame.length_m(7) == 7 * leaf
    assert frame.leaves_in_area(length) == length / leaf**2
    assert frame.area_m2(11) == 11 * leaf**2
    assert frame.leaf_area_m2 == leaf**2


@settings(max_examples=examples(300), deadline=None)
@given(lengths, leaf_sizes)
def test_rules_bracket_the_length(length, leaf):
    covering, within = cells_covering(length, leaf), cells_within(length, leaf)
    nearest = count_cells(length, leaf)
    assert covering * leaf >= length - 1e-12 * max(1.0, length)
    assert within <= covering + 1
    assert abs(nearest - length / leaf) <= 0.5
    assert math.floor(length / leaf) <= nearest <= math.ceil(length / leaf)


@settings(max_examples=examples(300), deadline=None)
@given(points, coordinates, leaf_sizes)
def test_raster_lookups_match_their_inline_formulas(xyz, within, leaf):
    xy, origin = xyz[:, :2], xyz[0, :2] - 3.0
    within = abs(within) / 100
    first, stop = cell_span(xy - within, xy + within, origin, leaf)
    assert np.array_equal(first, np.floor((xy - within - origin) / leaf).astype(np.int64))
    assert np.array_equal(stop, np.ceil((xy + within - origin) / leaf).astype(np.int64))
    corner = xy - leaf / 2
    assert np.array_equal(nearest_grid_lines(corner, origin, leaf), np.round((corner - origin) / leaf))


@settings(max_examples=examples(300), deadline=None)
@given(st.floats(-20.0, 20.0), st.floats(0.0, 6.0), st.floats(0.5, 6.0), origins, leaf_sizes)
def test_storey_rows_match_the_inline_formulas(floor_z, height, above_gap, origin, leaf):
    from app.enrich.storeys import Storey
    from app.enrich.wall_columns import StoreyRows

    storey = Storey(0, floor_z, floor_z + height, False, 10.0)
    above = Storey(1, floor_z + height + above_gap, floor_z + 2 * height + above_gap, False, 10.0)
    frame = frame_of(origin, leaf)
    rows = StoreyRows.of(storey, above, frame, k_top=10**6)
    assert rows.height_cells == max(1, round((storey.ceiling_z_m - storey.floor_z_m) / leaf))
    assert rows.k_floor == int(np.floor((storey.floor_z_m - origin[2]) / leaf))
    assert rows.k_next == int(np.floor((above.floor_z_m - origin[2]) / leaf))
    assert StoreyRows.of(storey, None, frame, k_top=41).k_next == 42


@settings(max_examples=examples(300), deadline=None)
@given(points, st.floats(0.0, 5.0), origins, leaf_sizes)
def test_cells_centred_in_a_range_match_the_inline_formulas(xyz, half, origin, leaf):
    lo, hi = xyz - half, xyz + half
    first, stop = cells_centred_in(lo, hi, origin, leaf)
    assert np.array_equal(first, np.ceil((lo - origin) / leaf - 0.5).astype(np.int64))
    assert np.array_equal(stop, np.floor((hi - origin) / leaf - 0.5).astype(np.int64) + 1)
    frame = frame_of(origin, leaf)
    z_lo, z_hi = float(lo[0, 2]), float(hi[0, 2])
    k_first, k_stop = frame.rows_centred_in(z_lo, z_hi)
    assert k_first == math.ceil((z_lo - origin[2]) / leaf - 0.5)
    assert k_stop - 1 == math.floor((z_hi - origin[2]) / leaf - 0.5)
    xy_first, xy_stop = frame.cells_centred_in(lo[:, :2], hi[:, :2], slice(0, 2))
    assert np.array_equal(xy_first, first[:, :2]) and np.array_equal(xy_stop, stop[:, :2])
    centres = cell_centres(np.arange(k_first, k_stop), origin[2], leaf)
    assert np.all((centres >= z_lo - 1e-9) & (centres <= z_hi + 1e-9))


@settings(max_examples=examples(300), deadline=None)
@given(lengths, leaf_sizes, st.integers(0, 30))
def test_tolerant_ceilings_match_the_inline_formulas(length, leaf, whole):
    for value in (length, whole * leaf):
        assert cells_covering(value, leaf, whole_exact=True) == math.ceil(value / leaf - 1e-9)
        assert cells_covering(value, leaf) == math.ceil(value / leaf)
        assert frame_of(np.zeros(3), leaf).cells_covering(value, whole_exact=True) == math.ceil(
            value / leaf - 1e-9
        )
    assert cells_covering(whole * leaf, leaf, whole_exact=True) == whole
    array = np.array([length, whole * leaf])
    assert np.array_equal(cells_covering(array, leaf), np.ceil(array / leaf).astype(np.int64))


@settings(max_examples=examples(300), deadline=None)
@given(st.floats(1.0, 200.0), leaf_sizes, st.integers(0, 12))
def test_power_of_two_cells_match_the_inline_formula(cells, leaf, exponent):
    for value in (cells * leaf, 2**exponent * leaf):
        expected = 2 ** int(math.floor(math.log2(value / leaf) + 1e-9))
        assert power_of_two_cells_within(value, leaf) == expected
        assert frame_of(np.zeros(3), leaf).power_of_two_cells_within(value) == expected
    assert power_of_two_cells_within(2**exponent * leaf, leaf) == 2**exponent


@settings(max_examples=examples(300), deadline=None)
@given(st.floats(-20.0, 20.0), st.floats(0.0, 1.0), origins, leaf_sizes, st.integers(-50, 50))
def test_first_row_at_or_above_matches_the_inline_formula(floor_z, offset, origin, leaf, row):
    frame = frame_of(origin, leaf)
    for z in (floor_z + offset, origin[2] + row * leaf):
        assert frame.row_at_or_above(z) == math.ceil((z - origin[2]) / leaf - 1e-9)
        assert first_line_at_or_above(z, origin[2], leaf) == frame.row_at_or_above(z)


@settings(max_examples=examples(300), deadline=None)
@given(st.lists(st.integers(-1000, 1000), min_size=1, max_size=6).map(np.array), st.floats(0.0, 40.0),
       coordinates, leaf_sizes)
def test_corners_lengths_and_areas_match_the_inline_formulas(cells, area, origin, leaf):
    assert np.array_equal(cell_corners(cells, origin, leaf), origin + cells * leaf)
    assert np.array_equal(length_of_cells(cells, leaf), cells * leaf)
    frame = frame_of(np.zeros(3), leaf)
    assert frame.leaves_covering_area(area) == math.ceil(area / leaf**2)
    assert np.array_equal(frame.length_m(cells), cells * leaf)


@settings(max_examples=examples(300), deadline=None)
@given(lengths, leaf_sizes)
def test_window_cells_match_the_inline_formula(length, leaf):
    cells = max(1, round(length / leaf))
    assert frame_of(np.zeros(3), leaf).window_cells(length) == cells + 1 - cells % 2

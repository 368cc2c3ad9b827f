"""Per-leaf plane normals: closed-form eigen-decomposition, neighbour sums, orientation classes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.enrich.normals import (
    ORIENT_HORIZONTAL,
    ORIENT_OTHER,
    ORIENT_UNKNOWN,
    ORIENT_VERTICAL,
    classify_orientation,
    leaf_normals,
    plane_fit,
)

OUTER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
FACES = ((-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1))


def leaf_sums(points: np.ndarray, leaf_size_m: float):
    """Reference grouping of points into cells: (ijk, counts, sum_xyz, sum_outer, neighbours)."""
    cells = np.floor(points / leaf_size_m).astype(np.int64)
    ijk, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    sum_xyz = np.stack([np.bincount(inverse, points[:, a]) for a in range(3)], axis=1)
    sum_outer = np.stack([np.bincount(inverse, points[:, a] * points[:, b]) for a, b in OUTER], axis=1)
    position = {tuple(c): n for n, c in enumerate(ijk.tolist())}
    neighbours = np.array([[position.get((i + di, j + dj, k + dk), -1) for di, dj, dk in FACES]
                           for i, j, k in ijk.tolist()], dtype=np.int64)
    return ijk, counts, sum_xyz, sum_outer, neighbours


def sums_of(points: np.ndarray):
    return (np.array([len(points)]), points.sum(axis=0)[None],
            np.array([[np.sum(points[:, a] * points[:, b]) for a, b in OUTER]]))


def test_leaves_of_a_tilted_plane_have_the_plane_normal():
    rng = np.random.default_rng(3)
    normal = np.array([0.3, -0.2, 0.9])
    normal /= np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    uv = rng.uniform(0.0, 2.0, (20_000, 2))
    points = 10.0 + uv[:, :1] * u + uv[:, 1:] * v + rng.normal(0.0, 0.001, (20_000, 1)) * normal
    _, counts, sum_xyz, sum_outer, neighbours = leaf_sums(points, 0.1)
    normals, planarity = leaf_normals(counts, sum_xyz, sum_outer, neighbours)
    alignment = np.abs(normals.astype(np.float64) @ normal)
    assert np.median(alignment) > 0.9999
    assert np.mean(alignment > 0.99) > 0.98
    assert np.all(normals[:, 2] >= 0)
    assert np.median(planarity) > 0.5


def test_neighbour_sums_equal_a_direct_fit_of_the_union():
    rng = np.random.default_rng(5)
    points = rng.uniform(0.0, 0.3, (400, 3))
    ijk, counts, sum_xyz, sum_outer, neighbours = leaf_sums(points, 0.1)
    normals, planarity = leaf_normals(counts, sum_xyz, sum_outer, neighbours)
    cells = np.floor(points / 0.1).astype(np.int64)
    for leaf in (0, len(ijk) // 2, len(ijk) - 1):
        members = [leaf] + [n for n in neighbours[leaf] if n >= 0]
        union = points[(cells[:, None, :] == ijk[members][None]).all(axis=2).any(axis=1)]
        expected_normal, expected_planarity = plane_fit(*sums_of(union))
        assert abs(float(normals[leaf] @ expected_normal[0])) == pytest.approx(1.0, abs=1e-5)
        assert planarity[leaf] == pytest.approx(expected_planarity[0], abs=1e-5)


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9), st.floats(1e-4, 0.3), st.floats(-500.0, 500.0))
def test_closed_form_matches_numpy_eigh(entries, thinness, offset):
    # a covariance with a clear smallest eigenvalue, its points centred far from the origin
    basis, _ = np.linalg.qr(np.array(entries).reshape(3, 3) + 3.0 * np.eye(3))
    eigenvalues = np.array([1.0, 0.5, thinness * 0.5])
    cov = basis @ np.diag(eigenvalues) @ basis.T
    mean = np.full(3, offset)
    n = 50.0
    outer = (cov + np.outer(mean, mean)) * n
    normals, planarity = plane_fit(np.array([n]), (mean * n)[None],
                                   np.array([[outer[a, b] for a, b in OUTER]]))
    w, v = np.linalg.eigh(cov)
    assert abs(float(normals[0] @ v[:, 0])) == pytest.approx(1.0, abs=1e-4)
    assert planarity[0] == pytest.approx((w[1] - w[0]) / w[2], abs=1e-4)


def test_too_few_points_give_an_unknown_orientation():
    normals, planarity = plane_fit(np.array([2, 0]), np.zeros((2, 3)), np.zeros((2, 6)), min_points=3)
    assert np.all(normals == 0) and np.all(planarity == 0)
    for valid in (planarity > 0, np.ones(2, bool)):
        orientation = classify_orientation(normals, valid, horizontal_tolerance_deg=20,
                                           vertical_tolerance_deg=20)
        assert orientation.tolist() == [ORIENT_UNKNOWN, ORIENT_UNKNOWN]


def test_collinear_points_have_no_plane():
    line = np.column_stack([np.linspace(0, 1, 10), np.linspace(0, 2, 10), np.linspace(0, 3, 10)])
    _, planarity = plane_fit(*sums_of(line))
    assert planarity[0] == pytest.approx(0.0, abs=1e-6)


def test_orientation_classes_follow_the_tolerances():
    tilt = np.radians([0.0, 19.0, 21.0, 45.0, 69.0, 71.0, 90.0])
    normals = np.column_stack([np.sin(tilt), np.zeros_like(tilt), np.cos(tilt)])
    orientation = classify_orientation(normals, np.ones(len(tilt), bool), horizontal_tolerance_deg=20,
                                       vertical_tolerance_deg=20)
    assert orientation.dtype == np.int8
    assert orientation.tolist() == [ORIENT_HORIZONTAL, ORIENT_HORIZONTAL, ORIENT_OTHER, ORIENT_OTHER,
                                    ORIENT_OTHER, ORIENT_VERTICAL, ORIENT_VERTICAL]
    assert math.isclose(float(np.linalg.norm(normals[3])), 1.0)


def test_bad_neighbour_table_is_rejected():
    counts, sums, outer = np.ones(2), np.zeros((2, 3)), np.zeros((2, 6))
    with pytest.raises(ValueError, match="shape"):
        leaf_normals(counts, sums, outer, np.full((2, 5), -1))
    with pytest.raises(ValueError, match="outside"):
        leaf_normals(counts, sums, outer, np.full((2, 6), 2))

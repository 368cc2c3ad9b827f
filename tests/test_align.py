"""Automatic Manhattan alignment: rotation about z from wall normals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.align import estimate_rotation, rotate_about_z
from app.config import AlignConfig
from app.errors import InvalidPointCloud


def box_room(rng: np.random.Generator, size=(7.0, 4.5, 2.6), density=300.0, noise_m=0.01) -> np.ndarray:
    """Points on the floor, ceiling and four walls of an axis-aligned room, plus a desk inside it."""
    sx, sy, sz = size
    faces = []

    def face(u_len, v_len, place):
        n = int(u_len * v_len * density)
        u, v = rng.uniform(0, u_len, n), rng.uniform(0, v_len, n)
        faces.append(place(u, v))

    face(sx, sy, lambda u, v: np.c_[u, v, np.zeros_like(u)])
    face(sx, sy, lambda u, v: np.c_[u, v, np.full_like(u, sz)])
    face(sx, sz, lambda u, v: np.c_[u, np.zeros_like(u), v])
    face(sx, sz, lambda u, v: np.c_[u, np.full_like(u, sy), v])
    face(sy, sz, lambda u, v: np.c_[np.zeros_like(u), u, v])
    face(sy, sz, lambda u, v: np.c_[np.full_like(u, sx), u, v])
    face(1.6, 0.8, lambda u, v: np.c_[2.0 + u, 1.0 + v, np.full_like(u, 0.75)])
    points = np.concatenate(faces)
    return points + rng.normal(0.0, noise_m, points.shape)


@settings(max_examples=examples(12), deadline=None)
@given(st.floats(0.0, 40.0), st.integers(0, 2**16))
def test_rotation_of_a_box_room_is_recovered(angle_deg, seed):
    rng = np.random.default_rng(seed)
    room = box_room(rng)
    rotated = rotate_about_z(room, math.radians(angle_deg), np.array([3.0, 2.0])) + [85_000, 445_000, 3]
    estimate_deg = math.degrees(estimate_rotation(rotated, AlignConfig()))
    assert estimate_deg == pytest.approx(angle_deg, abs=0.5)


def test_estimate_is_folded_into_half_a_quadrant():
    rng = np.random.default_rng(1)
    room = box_room(rng, noise_m=0.0)
    for angle_deg, expected_deg in ((50.0, -40.0), (-30.0, -30.0), (95.0, 5.0)):
        rotated = rotate_about_z(room, math.radians(angle_deg), np.zeros(2))
        assert math.degrees(estimate_rotation(rotated, AlignConfig())) == pytest.approx(expected_deg, abs=0.2)


def test_undoing_the_estimate_aligns_the_walls():
    rng = np.random.default_rng(2)
    rotated = rotate_about_z(box_room(rng), math.radians(23.0), np.zeros(2))
    angle = estimate_rotation(rotated, AlignConfig())
    aligned = rotate_about_z(rotated, -angle, np.zeros(2))
    assert abs(math.degrees(estimate_rotation(aligned, AlignConfig()))) < 0.3


def test_rotate_about_z_round_trips_and_keeps_z():
    rng = np.random.default_rng(0)
    points = rng.uniform(-50, 50, (100, 3)).astype(np.float32)
    centre = np.array([12.0, -7.0, 99.0])
    there = rotate_about_z(points, 0.7, centre)
    assert there.dtype == np.float64
    np.testing.assert_allclose(there[:, 2], points[:, 2])
    np.testing.assert_allclose(rotate_about_z(there, -0.7, centre), points, atol=1e-9)
    # distances to the pivot axis are kept
    radius = np.hypot(*(points[:, :2] - centre[:2]).T)
    np.testing.assert_allclose(np.hypot(*(there[:, :2] - centre[:2]).T), radius, rtol=1e-6)


def test_cloud_without_walls_has_no_rotation():
    rng = np.random.default_rng(4)
    floor = np.c_[rng.uniform(0, 5, 5000), rng.uniform(0, 5, 5000), np.zeros(5000)]
    assert estimate_rotation(floor, AlignConfig()) == 0.0
    assert estimate_rotation(np.empty((0, 3)), AlignConfig()) == 0.0


def test_subsampling_keeps_the_estimate():
    rng = np.random.default_rng(6)
    rotated = rotate_about_z(box_room(rng, density=600.0), math.radians(17.0), np.zeros(2))
    full = estimate_rotation(rotated, AlignConfig())
    sampled = estimate_rotation(rotated, AlignConfig(max_points=len(rotated) // 4))
    assert math.degrees(sampled) == pytest.approx(math.degrees(full), abs=0.3)


def test_bad_shape_is_an_invalid_point_cloud():
    with pytest.raises(InvalidPointCloud):
        estimate_rotation(np.zeros((10, 2)), AlignConfig())

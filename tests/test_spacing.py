"""The leaf size follows the measured point spacing of the scan's surfaces."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.config import OctreeConfig
from app.octree.spacing import choose_leaf_size, surface_density


def _room(density_per_m2: float, rng: np.random.Generator) -> np.ndarray:
    """Random points on the floor, ceiling and four walls of a 6 x 4 x 2.7 m room."""
    faces = [  # (area, sampler)
        (24.0, lambda n: np.c_[rng.uniform(0, 6, n), rng.uniform(0, 4, n), np.zeros(n)]),
        (24.0, lambda n: np.c_[rng.uniform(0, 6, n), rng.uniform(0, 4, n), np.full(n, 2.7)]),
        (16.2, lambda n: np.c_[rng.uniform(0, 6, n), np.zeros(n), rng.uniform(0, 2.7, n)]),
        (16.2, lambda n: np.c_[rng.uniform(0, 6, n), np.full(n, 4.0), rng.uniform(0, 2.7, n)]),
        (10.8, lambda n: np.c_[np.zeros(n), rng.uniform(0, 4, n), rng.uniform(0, 2.7, n)]),
        (10.8, lambda n: np.c_[np.full(n, 6.0), rng.uniform(0, 4, n), rng.uniform(0, 2.7, n)]),
    ]
    return np.concatenate([sample(rng.poisson(area * density_per_m2)) for area, sample in faces])


@settings(max_examples=examples(15), deadline=None)
@given(density=st.floats(60.0, 4000.0), seed=st.integers(0, 2**16))
def test_density_of_a_room_is_measured_within_a_fifth(density: float, seed: int) -> None:
    xyz = _room(density, np.random.default_rng(seed))
    measured = surface_density(xyz, probe_m=0.25, max_samples=10**7)
    assert measured == pytest.approx(density, rel=0.2)


@pytest.mark.parametrize(
    ("density", "expected_m"), [(3000.0, 0.05), (800.0, 0.05), (300.0, 0.09), (150.0, 0.12), (60.0, 0.16)]
)
def test_sparser_scans_get_coarser_leaves_within_the_limits(density: float, expected_m: float) -> None:
    xyz = _room(density, np.random.default_rng(1))
    chosen = choose_leaf_size(xyz, OctreeConfig())
    assert chosen.leaf_size_m == pytest.approx(expected_m, abs=0.011)
    assert 0.05 <= chosen.leaf_size_m <= 0.16


def test_adaptive_off_keeps_the_configured_leaf() -> None:
    xyz = _room(100.0, np.random.default_rng(2))
    assert choose_leaf_size(xyz, OctreeConfig(adaptive=False)).leaf_size_m == 0.05


def test_a_strided_sample_measures_the_same_density() -> None:
    xyz = _room(1000.0, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    shuffled = xyz[rng.permutation(len(xyz))]
    full = surface_density(shuffled, probe_m=0.25, max_samples=10**7)
    sampled = surface_density(shuffled, probe_m=0.25, max_samples=len(xyz) // 10)
    assert sampled == pytest.approx(full, rel=0.15)

"""Reference pairs: half between rooms through doors, half across storeys, every profile planned."""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import three_rooms_and_stair

from app.sim.reference import reference_pairs
from app.sim.walkgrid import WalkGrid

PROFILES = ("person", "firefighter", "wheelchair")


@pytest.fixture(scope="module")
def scene_and_grid():
    scene = three_rooms_and_stair()
    return scene, WalkGrid.build(scene, cell_m=0.05)


def test_pairs_split_between_rooms_and_storeys(scene_and_grid) -> None:
    scene, grid = scene_and_grid
    pairs = reference_pairs(scene, grid, n_pairs=6, rng=np.random.default_rng(3))
    assert len(pairs) == 6 * len(PROFILES)
    assert [p.profile for p in pairs[:3]] == list(PROFILES)
    same = [p for p in pairs if p.same_storey]
    cross = [p for p in pairs if not p.same_storey]
    assert len(same) == len(cross) == 9
    # one storey: two different rooms, so the person's route passes a doorway
    assert all(p.reachable and p.through_door for p in same if p.profile == "person")
    for p in same:  # the upper storey is one room: same-storey pairs are downstairs, in different rooms
        assert p.start_xyz[2] == p.goal_xyz[2] == 0.0
        assert np.searchsorted([4.0, 8.0], p.start_xyz[0]) != np.searchsorted([4.0, 8.0], p.goal_xyz[0])
    # storeys are joined by a stair only: the wheelchair never gets across
    assert all(p.reachable for p in cross if p.profile == "person")
    assert not any(p.reachable for p in cross if p.profile == "wheelchair")
    assert all(np.isinf(p.length_m) for p in cross if not p.reachable)


def test_points_lie_on_the_walking_surface_and_are_reproducible(scene_and_grid) -> None:
    scene, grid = scene_and_grid
    pairs = reference_pairs(scene, grid, n_pairs=4, rng=np.random.default_rng(5), profiles=("person",))
    again = reference_pairs(scene, grid, n_pairs=4, rng=np.random.default_rng(5), profiles=("person",))
    ends = np.array([[p.start_xyz, p.goal_xyz] for p in pairs]).reshape(-1, 3)
    np.testing.assert_array_equal(ends, np.array([[p.start_xyz, p.goal_xyz] for p in again]).reshape(-1, 3))
    assert set(np.round(ends[:, 2], 9)) <= {0.0, 3.0}
    assert all(p.length_m >= np.linalg.norm(p.goal_xyz - p.start_xyz) - 1e-9 for p in pairs)

"""The walking scanner's path: every room, up the stair, head height above the floor, steady speed."""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import roof, three_rooms_and_stair

from app.errors import InvalidConfig
from app.sim.scene import SceneBuilder, StoreyTruth
from app.sim.trajectory import Trajectory, walking_trajectory
from app.sim.walkgrid import WalkGrid

HEAD_M = 1.6


@pytest.fixture(scope="module")
def scene():
    return three_rooms_and_stair()


@pytest.fixture(scope="module")
def grid(scene) -> WalkGrid:
    return WalkGrid.build(scene, cell_m=0.1)


@pytest.fixture(scope="module")
def walk(scene, grid) -> Trajectory:
    return walking_trajectory(scene, rng=np.random.default_rng(7), grid=grid, speed_mps=0.8)


def test_walk_enters_every_room_and_climbs_the_stair(walk: Trajectory) -> None:
    x, z = walk.positions[:, 0], walk.positions[:, 2]
    on_ground = np.abs(z - HEAD_M) < 0.05
    for x0, x1 in ((0.0, 4.0), (4.0, 8.0), (8.0, 13.5)):
        inside = on_ground & (x > x0 + 1.0) & (x < x1 - 1.0)  # well past the doorway
        assert inside.any(), (x0, x1)
    assert (z > 3.0 + HEAD_M - 0.1).any()
    assert (walk.positions[z > 3.0 + HEAD_M - 0.1, 0] < 6.0).any()  # and walks on upstairs


def test_walk_carries_the_head_above_the_walking_surface(walk: Trajectory, grid: WalkGrid) -> None:
    column = grid.column_of(walk.positions[:, :2])
    assert (column >= 0).all()
    owner, span = grid.spans_of_columns(column)
    drop = walk.positions[owner, 2] - grid.span_z_m[span]
    # smoothing over the stair's treads moves the head by less than a riser
    standing = np.bincount(owner[np.abs(drop - HEAD_M) < 0.12], minlength=len(column)) > 0
    assert standing.all()
    flat = np.abs(walk.positions[:, 2] - HEAD_M) < 1e-9
    assert flat.mean() > 0.3


def test_walk_keeps_the_speed(walk: Trajectory) -> None:
    step = np.linalg.norm(np.diff(walk.positions, axis=0), axis=1)
    dt = np.diff(walk.time_s)
    assert walk.time_s[0] == 0.0 and (dt > 0).all()
    assert np.median(step / dt) == pytest.approx(0.8, rel=1e-6)
    assert (step / dt <= 0.8 + 1e-9).all()
    assert np.median(step) == pytest.approx(0.1, rel=1e-6)


def test_walk_is_deterministic_per_seed(scene, grid: WalkGrid, walk: Trajectory) -> None:
    again = walking_trajectory(scene, rng=np.random.default_rng(7), grid=grid, speed_mps=0.8)
    np.testing.assert_array_equal(again.positions, walk.positions)
    np.testing.assert_array_equal(again.time_s, walk.time_s)


def test_scene_without_walkable_surface_is_refused() -> None:
    b = SceneBuilder()
    roof(b, 0, 0, 5, 5)
    with pytest.raises(InvalidConfig, match="no walkable surface"):
        walking_trajectory(b.build(storeys=(StoreyTruth(0, 0.0, 2.6),), name="ceiling only"),
                           rng=np.random.default_rng(0))


@pytest.mark.parametrize("speed", [0.3, 2.0])
def test_speed_out_of_range_is_refused(scene, grid: WalkGrid, speed: float) -> None:
    with pytest.raises(InvalidConfig, match="speed"):
        walking_trajectory(scene, rng=np.random.default_rng(0), grid=grid, speed_mps=speed)

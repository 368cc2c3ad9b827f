"""The reference planner on hand-built scenes: lengths against geometry, what each body passes."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from sim_scenes import corner_scene, door_scene, moved, ramp_scene, stair_scene

from app.profiles import BUILTIN_PROFILES
from app.sim.scene import CEILING, SceneBuilder, StoreyTruth
from app.sim.walkgrid import WalkGrid

ACROSS_DOOR = ((2.0, 2.0, 0.0), (6.0, 2.0, 0.0))


def corner_length(radius_m: float, start_xy=(2.0, 1.0), goal_xy=(6.0, 1.0)) -> float:
    """Shortest way from start to goal over the top of the wall x ∈ [3.9, 4.1], y ≤ 4, kept radius_m off.

    Start and goal lie on y = 1; the upper chain of the convex hull of them and the offset wall above that
    line is the taut string, the lower chain the straight segment between them.
    """
    offset = shapely.box(3.9, 0, 4.1, 4).buffer(radius_m, quad_segs=256).intersection(shapely.box(0, 1, 8, 6))
    hull = shapely.union_all([offset, shapely.MultiPoint([start_xy, goal_xy])]).convex_hull
    return hull.length - float(np.hypot(*np.subtract(goal_xy, start_xy)))


@pytest.fixture(scope="module")
def corner_grid() -> WalkGrid:
    return WalkGrid.build(corner_scene())


def test_open_floor_route_is_straight(corner_grid: WalkGrid) -> None:
    start, goal = np.array([0.7, 4.6, 0.0]), np.array([7.3, 5.4, 0.0])
    route = corner_grid.route(start, goal, "person")
    assert route.reachable
    assert route.length_m == pytest.approx(np.linalg.norm(goal - start), rel=0.02)
    np.testing.assert_allclose(route.polyline[[0, -1]], [start, goal], atol=1e-9)


@pytest.mark.parametrize("profile", ["person", "firefighter"])
def test_route_around_a_wall_corner_keeps_the_body_radius(corner_grid: WalkGrid, profile: str) -> None:
    route = corner_grid.route((2.0, 1.0, 0.0), (6.0, 1.0, 0.0), profile)
    expected = corner_length(BUILTIN_PROFILES[profile].radius_m)
    assert route.reachable
    assert route.length_m == pytest.approx(expected, rel=0.03)


def test_collision_fraction_zero_on_reference_positive_through_wall(corner_grid: WalkGrid) -> None:
    route = corner_grid.route((2.0, 1.0, 0.0), (6.0, 1.0, 0.0), "firefighter")
    assert corner_grid.collision_fraction(route.polyline, "firefighter") == 0.0
    straight = np.array([[2.0, 1.0, 0.0], [6.0, 1.0, 0.0]])
    fraction = corner_grid.collision_fraction(straight, "person")
    # the body overlaps the 0.2 m wall over about 0.2 + 2 × 0.225 m of the 4 m line
    assert 0.1 < fraction < 0.25


@pytest.mark.parametrize(("width_m", "passes"), [(0.9, {"person": True, "firefighter": True}),
                                                 (0.7, {"person": True, "firefighter": False})])
def test_door_width_decides_who_passes(width_m: float, passes: dict[str, bool]) -> None:
    grid = WalkGrid.build(door_scene(width_m))
    for profile, expected in passes.items():
        route = grid.route(*ACROSS_DOOR, profile)
        assert route.reachable is expected, (profile, route.reason)
        if expected:
            assert route.length_m == pytest.approx(4.0, rel=0.02)
        else:
            assert "not connected" in route.reason


def test_low_lintel_blocks_the_person() -> None:
    grid = WalkGrid.build(door_scene(0.9, height_m=1.7))
    assert not grid.route(*ACROSS_DOOR, "person").reachable


def test_low_threshold_passes_person_and_wheelchair() -> None:
    grid = WalkGrid.build(door_scene(1.2, threshold_m=0.02))
    for profile in ("person", "wheelchair"):
        route = grid.route(*ACROSS_DOOR, profile)
        assert route.reachable, profile
        assert route.length_m == pytest.approx(4.0, rel=0.02)


def test_shut_door_leaf_blocks() -> None:
    grid = WalkGrid.build(door_scene(0.9, leaf="shut"))
    assert not grid.route(*ACROSS_DOOR, "person").reachable


def test_stair_connects_storeys_for_the_person_not_the_wheelchair() -> None:
    grid = WalkGrid.build(stair_scene())
    start, goal = (0.5, 2.5, 0.0), (8.0, 2.0, 3.0)
    route = grid.route(start, goal, "person")
    assert route.reachable
    assert route.polyline[:, 2].max() == pytest.approx(3.0)
    # at least the stair's run (4 m) and rise (3 m) plus the walk to and from it
    assert route.length_m > 8.0
    assert grid.collision_fraction(route.polyline, "person") == 0.0
    blocked = grid.route(start, goal, "wheelchair")
    assert not blocked.reachable and "not connected" in blocked.reason


@pytest.mark.parametrize(("gradient", "reachable"), [(1 / 15, True), (1 / 8, False)])
def test_ramp_takes_the_wheelchair_when_gentle(gradient: float, reachable: bool) -> None:
    grid = WalkGrid.build(ramp_scene(gradient))
    start, goal = (1.0, 0.75, 0.0), (13.0, 1.5, 0.6)
    assert grid.route(start, goal, "wheelchair").reachable is reachable
    assert grid.route(start, goal, "person").reachable


def test_end_without_a_usable_surface_is_unreachable_with_reason(corner_grid: WalkGrid) -> None:
    route = corner_grid.route((-1.0, 1.0, 0.0), (6.0, 1.0, 0.0), "person")  # off the building
    assert not route.reachable and route.reason.startswith("start")
    route = corner_grid.route((2.0, 1.0, 0.0), (6.0, 1.0, 1.2), "person")  # 1.2 m above the floor
    assert not route.reachable and route.reason.startswith("goal")
    assert route.polyline.shape == (0, 3) and route.length_m == np.inf


def test_rotated_far_copy_gives_the_same_lengths() -> None:
    cases = [(corner_scene(), ((2.0, 1.0, 0.0), (6.0, 1.0, 0.0)), "person"),
             (door_scene(0.9), ACROSS_DOOR, "firefighter"),
             (stair_scene(), ((0.5, 2.5, 0.0), (8.0, 2.0, 3.0)), "person")]
    for scene, (start, goal), profile in cases:
        expected = WalkGrid.build(scene).route(start, goal, profile).length_m
        far, move = moved(scene, 30.0, 1e5)
        route = WalkGrid.build(far).route(move(start), move(goal), profile)
        assert route.reachable, (scene.name, route.reason)
        assert route.length_m == pytest.approx(expected, rel=0.02), scene.name
        assert far.bounds()[0, 0] > 9e4 and route.polyline[:, 0].min() > 9e4


def test_headroom_ends_at_the_underside_above() -> None:
    b = SceneBuilder()
    b.add_box((0, 0, -0.2), (2, 2, 0), top=CEILING, bottom=CEILING, sides=CEILING)  # not walkable
    b.add_box((0, 0, 2.0), (2, 2, 2.2), top=CEILING, bottom=CEILING, sides=CEILING)
    assert WalkGrid.build(b.build(storeys=(StoreyTruth(0, 0.0, 2.0),))).n_spans == 0
    grid = WalkGrid.build(door_scene(0.9), cell_m=0.1)
    room = grid.column_of(np.array([[1.0, 1.0]]))[0]
    spans = slice(grid.span_start[room], grid.span_start[room + 1])
    np.testing.assert_allclose(grid.span_z_m[spans], [0.0], atol=1e-9)
    np.testing.assert_allclose(grid.span_top_m[spans], [2.6], atol=1e-9)


def test_route_never_jumps_between_levels_of_one_column() -> None:
    grid = WalkGrid.build(stair_scene())
    route = grid.route((7.0, 2.5, 0.0), (7.0, 2.5, 3.0), "person")  # under the platform, then on it
    assert route.reachable
    # ground to the stair foot, up the flight (4 m run, 3 m rise), back along the platform
    assert route.length_m > 2 * 5.0
    slope = np.abs(np.diff(route.polyline[:, 2])) / np.maximum(
        np.linalg.norm(np.diff(route.polyline[:, :2], axis=0), axis=1), 1e-9)
    assert slope.max() < 1.2
    assert grid.collision_fraction(route.polyline, "person") == 0.0

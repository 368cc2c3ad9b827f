"""Synthetic buildings: determinism, labels, stair geometry, transforms, files, trajectory, validation."""

from __future__ import annotations

import functools
import math

import laspy
import numpy as np
import pytest

from app.constants import DIRECTIONS, LeafClass
from app.errors import InvalidConfig
from app.synth import SUITE, BuildingSpec, SyntheticScan, generate, large_spec, write_scan
from app.synth.geometry import CEILING_PANEL, LANDING, OBSTACLE, SLAB, STEP, WALL

SPARSE = 40.0  # points per m2: enough for every surface, fast


@functools.cache
def scan_of(spec: BuildingSpec) -> SyntheticScan:
    return generate(spec)


def sparse(name: str, **changes: object) -> BuildingSpec:
    return SUITE[name].replace(density_per_m2=SPARSE, **changes)


def test_same_seed_same_scan_other_seed_other_scan() -> None:
    spec = sparse("simple", seed=3)
    a, b = generate(spec), generate(spec)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.truth_class, b.truth_class)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    c = generate(spec.replace(seed=4))
    assert len(c.points) != len(a.points) or not np.array_equal(c.points, a.points)


def test_points_come_in_random_order() -> None:
    scan = scan_of(sparse("simple"))
    changes = np.count_nonzero(np.diff(scan.truth_class.astype(int)))
    assert changes > 0.3 * len(scan.points)  # sorted by surface, there would be a few hundred changes


def test_every_class_present_with_sane_fractions() -> None:
    scan = scan_of(sparse("three_mixed"))
    share = {c: float(np.mean(scan.truth_class == c)) for c in LeafClass}
    assert share[LeafClass.UNCLASSIFIED] == 0.0
    for c in (LeafClass.FLOOR, LeafClass.CEILING, LeafClass.WALL):
        assert 0.1 < share[c] < 0.6, (c, share)
    assert 0.001 < share[LeafClass.STAIR] < 0.05
    assert 0.01 < share[LeafClass.OBSTACLE] < 0.3
    assert set(np.unique(scan.truth_storey)) == {0, 1, 2}
    assert set(np.unique(scan.truth_flight)) == {-1, 0, 1}
    stair = scan.truth_class == LeafClass.STAIR
    assert np.all(scan.truth_flight[stair] >= 0)


def test_single_storey_has_no_stairs_and_empty_building_only_railings() -> None:
    single = scan_of(sparse("single_storey"))
    assert not np.any(single.truth_class == LeafClass.STAIR)
    assert np.all(single.truth_flight == -1)
    empty = scan_of(sparse("empty_no_traj"))
    obstacle = empty.truth_class == LeafClass.OBSTACLE
    hall_x0 = empty.model.plan.hall[0]
    # only the railings of the flight and around its stairwell remain
    assert obstacle.any() and np.all(empty.model.to_local(empty.points[obstacle])[:, 0] > hall_x0 - 0.05)
    assert len(empty.trajectory) == 0


@pytest.mark.parametrize("name", ["simple", "minus_y_landing", "open_risers_landing", "four_straight"])
def test_stair_points_lie_in_their_flight(name: str) -> None:
    scan = scan_of(sparse(name, noise_m=0.0))
    local = scan.model.to_local(scan.points)
    stair = scan.truth_class == LeafClass.STAIR
    for flight in scan.model.flights:
        mine = local[stair & (scan.truth_flight == flight.id)]
        assert len(mine) > 50
        x0, y0, x1, y1 = flight.footprint
        assert np.all((mine[:, 0] >= x0 - 1e-6) & (mine[:, 0] <= x1 + 1e-6))
        assert np.all((mine[:, 1] >= y0 - 1e-6) & (mine[:, 1] <= y1 + 1e-6))
        assert mine[:, 2].min() >= flight.z_bottom - 0.5  # solid steps reach below the first tread
        assert mine[:, 2].max() <= flight.z_top + 1e-6
        assert np.all(scan.truth_storey[stair & (scan.truth_flight == flight.id)] == flight.storey)
    landing = scan.truth_landing
    assert landing.any() == scan.spec.landing
    assert np.all(scan.truth_class[landing] == LeafClass.STAIR)


@pytest.mark.parametrize("direction", sorted(DIRECTIONS))
def test_flight_rises_in_its_direction(direction: str) -> None:
    spec = BuildingSpec(stair_directions=(direction,), density_per_m2=SPARSE, noise_m=0.0, seed=1)
    scan = scan_of(spec)
    local = scan.model.to_local(scan.points[scan.truth_class == LeafClass.STAIR])
    dx, dy = DIRECTIONS[direction].unit_xy
    run = local[:, 0] * dx + local[:, 1] * dy
    slope = np.polyfit(run, local[:, 2], 1)[0]
    flight = scan.model.flights[0]
    assert flight.direction == direction
    assert 0.7 < slope / (flight.riser_m / flight.tread_m) < 1.3


def test_riser_and_tread_within_building_code() -> None:
    for spec in SUITE.values():
        scan_spec = spec.replace(density_per_m2=1.0, write_trajectory=False)
        for flight in generate(scan_spec).model.flights:
            assert flight.riser_m <= 0.21 and flight.tread_m >= 0.185
            assert math.isclose(flight.riser_m * flight.n_risers, flight.z_top - flight.z_bottom)


def test_rotation_and_offset_map_back_to_the_unrotated_building() -> None:
    plain = scan_of(sparse("simple", noise_m=0.0))
    moved = scan_of(sparse("simple", noise_m=0.0, rotation_deg=33.0, offset_m=(85000.0, 445000.0, 12.0)))
    c, s = math.cos(math.radians(-33.0)), math.sin(math.radians(-33.0))
    shifted = moved.points - [85000.0, 445000.0, 12.0]
    back = np.column_stack([c * shifted[:, 0] - s * shifted[:, 1], s * shifted[:, 0] + c * shifted[:, 1],
                            shifted[:, 2]])
    np.testing.assert_allclose(np.sort(back, axis=0), np.sort(plain.points, axis=0), atol=1e-6)
    length, width = plain.spec.footprint_m
    assert back[:, 0].min() >= 0.3 - 1e-6 and back[:, 0].max() <= length - 0.3 + 1e-6
    assert back[:, 1].min() >= 0.3 - 1e-6 and back[:, 1].max() <= width - 0.3 + 1e-6
    assert np.ptp(moved.points[:, 0]) > length  # really rotated: the world x extent grows


def _inside_xy(points: np.ndarray, lo: np.ndarray, hi: np.ndarray, shrink: float) -> np.ndarray:
    return ((points[:, None, 0] > lo[None, :, 0] + shrink) & (points[:, None, 0] < hi[None, :, 0] - shrink)
            & (points[:, None, 1] > lo[None, :, 1] + shrink) & (points[:, None, 1] < hi[None, :, 1] - shrink))


def test_hidden_surfaces_are_not_sampled() -> None:
    scan = scan_of(sparse("three_mixed", noise_m=0.0, furniture_density=1.0))
    local = scan.model.to_local(scan.points)
    b = scan.model.boxes
    floor = local[scan.truth_class == LeafClass.FLOOR]
    standing = (b.kind == WALL) | (b.kind == OBSTACLE)
    on_floor = standing & np.isin(np.round(b.lo[:, 2], 6), np.round(scan.model.floor_z, 6))
    assert on_floor.sum() > 20
    at_foot = np.isclose(floor[:, 2][:, None], b.lo[on_floor, 2][None, :])
    assert not (at_foot & _inside_xy(floor, b.lo[on_floor], b.hi[on_floor], 0.01)).any()  # none under walls
    tall = (b.kind == OBSTACLE) & (b.hi[:, 2] - b.lo[:, 2] > 1.75) & (b.flight < 0)
    assert tall.any()
    top_points = np.isclose(local[:, 2][:, None], b.hi[tall, 2][None, :], atol=1e-9)
    assert not (top_points & _inside_xy(local, b.lo[tall], b.hi[tall], 0.01)).any()  # no locker tops
    panels = b.kind == CEILING_PANEL
    ceiling = local[scan.truth_class == LeafClass.CEILING]
    gap = ceiling[:, 2][:, None] - b.hi[panels, 2][None, :]
    above = (gap > 0.01) & (gap < 1.0)
    assert panels.any() and not (above & _inside_xy(ceiling, b.lo[panels], b.hi[panels], 0.02)).any()


def test_stray_points_are_unclassified_and_inside() -> None:
    scan = scan_of(sparse("cluttered"))
    stray = scan.truth_class == LeafClass.UNCLASSIFIED
    assert 0.007 < stray.mean() < 0.013
    assert np.all(scan.truth_storey[stray] == -1) and np.all(scan.truth_flight[stray] == -1)
    local = scan.model.to_local(scan.points[stray])
    assert local[:, :2].min() > 0.29 and local[:, 0].max() < scan.spec.footprint_m[0] - 0.29


def test_floor_holes_remove_about_the_requested_share() -> None:
    base = scan_of(sparse("simple"))
    holed = scan_of(sparse("simple", floor_hole_fraction=0.2))
    ratio = np.sum(holed.truth_class == LeafClass.FLOOR) / np.sum(base.truth_class == LeafClass.FLOOR)
    assert 0.65 < ratio < 0.9
    walls = np.sum(holed.truth_class == LeafClass.WALL) / np.sum(base.truth_class == LeafClass.WALL)
    assert 0.97 < walls < 1.03


def _walking_surface_z(scan: SyntheticScan, local: np.ndarray) -> np.ndarray:
    """Brute-force: the highest slab, tread or landing top below each point."""
    b = scan.model.boxes
    walkable = (b.kind == SLAB) | (b.kind == STEP) | (b.kind == LANDING)
    lo, hi = b.lo[walkable], b.hi[walkable]
    covers = _inside_xy(local, lo, hi, -1e-9) & (hi[None, :, 2] <= local[:, None, 2])
    return np.where(covers, hi[None, :, 2], -np.inf).max(axis=1)


@pytest.mark.parametrize("name", ["simple", "minus_y_landing", "four_straight"])
def test_trajectory_rides_above_the_walking_surface(name: str) -> None:
    scan = scan_of(sparse(name))
    local = scan.model.to_local(scan.trajectory)
    height = local[:, 2] - _walking_surface_z(scan, local)
    assert np.all((height > 1.2) & (height < 1.8)), (height.min(), height.max())
    steps = np.linalg.norm(np.diff(scan.trajectory, axis=1 - 1), axis=1)
    assert steps.max() <= 0.1 + 1e-9 and np.median(steps) > 0.09
    assert local[:, 2].max() > scan.model.floor_z[-1]  # it reaches the top storey


@pytest.mark.parametrize("suffix", [".laz", ".las"])
def test_files_round_trip(tmp_path, suffix: str) -> None:
    scan = scan_of(sparse("rd_rotated"))
    paths = write_scan(scan, tmp_path / f"b{suffix}")
    assert [p.name for p in paths] == [f"b{suffix}", "b.truth.npz", "b.traj.las"]
    las = laspy.read(paths[0])
    assert las.header.version.minor == 4 and las.header.point_format.id == 6
    assert las.header.are_points_compressed == (suffix == ".laz")
    assert len(las.points) == len(scan.points)
    assert not np.any(np.asarray(las.classification))  # no truth inside the LAS
    np.testing.assert_allclose(las.xyz, scan.points, atol=0.0006)
    truth = np.load(paths[1])
    for key, values in (("class", scan.truth_class), ("storey", scan.truth_storey),
                        ("flight", scan.truth_flight), ("landing", scan.truth_landing)):
        np.testing.assert_array_equal(truth[key], values)
    assert truth["storey_floor_z"].shape == (2,) and truth["flight_direction"].tolist() == ["-y"]
    corners = truth["flight_footprint_world"][0]
    inside = scan.points[scan.truth_class == LeafClass.STAIR][:, :2]
    assert corners.min(axis=0)[0] - 0.05 <= inside[:, 0].min()
    assert inside[:, 0].max() <= corners.max(axis=0)[0] + 0.05
    traj = laspy.read(paths[2])
    np.testing.assert_allclose(traj.xyz, scan.trajectory, atol=0.0006)
    assert np.all(np.diff(np.asarray(traj.gps_time)) > 0)


def test_no_trajectory_file_when_not_wanted(tmp_path) -> None:
    paths = write_scan(scan_of(sparse("empty_no_traj")), tmp_path / "e.laz")
    assert [p.name for p in paths] == ["e.laz", "e.truth.npz"]
    with pytest.raises(InvalidConfig):
        write_scan(scan_of(sparse("empty_no_traj")), tmp_path / "e.txt")


def test_large_spec_hits_its_target() -> None:
    target = 150_000
    n = len(generate(large_spec(target).replace(write_trajectory=False)).points)
    assert 0.8 * target < n < 1.2 * target


@pytest.mark.parametrize("changes", [
    {"storeys": 0, "stair_directions": ()},
    {"storeys": 5, "stair_directions": ("+x",) * 4},
    {"storeys": 3, "stair_directions": ("+x",)},
    {"stair_directions": ("+z",)},
    {"noise_m": -0.01},
    {"density_per_m2": 0.0},
    {"footprint_m": (8.0, 12.0)},
    {"narrow_door_width_m": 0.3},
    {"entrance_width_m": 2.5},
    {"furniture_density": 1.5},
])
def test_spec_validation(changes: dict) -> None:
    with pytest.raises(InvalidConfig):
        BuildingSpec(**changes)


def test_too_small_footprint_for_the_stairs_is_reported() -> None:
    with pytest.raises(InvalidConfig, match="footprint"):
        generate(BuildingSpec(footprint_m=(14.0, 10.0), stair_directions=("+x",), tread_m=0.35,
                              density_per_m2=1.0))

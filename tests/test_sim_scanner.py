"""The walking scanner on tiny hand-built scenes, and the truth files it writes."""

from __future__ import annotations

import dataclasses

import laspy
import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("embreex")

from app.errors import InvalidConfig  # noqa: E402
from app.evaluate import evaluate_arrays  # noqa: E402
from app.sim.scanner import ScannerConfig, SimulatedScan, scan_scene  # noqa: E402
from app.sim.scene import (  # noqa: E402
    CEILING,
    FLOOR,
    OBSTACLE,
    UNCLASSIFIED,
    WALL,
    DoorTruth,
    FlightTruth,
    Scene,
    SceneBuilder,
    StoreyTruth,
)
from app.sim.trajectory import Trajectory  # noqa: E402
from app.sim.truth_io import read_simulated_truth, write_simulated  # noqa: E402

NO_GHOSTS = ScannerConfig(ghost_people=0)


def room(builder: SceneBuilder, x1: float, y1: float, height_m: float = 3.0) -> None:
    """A closed room [0, x1] × [0, y1] × [0, height] with 0.2 m slabs and walls (all outside it)."""
    t = 0.2
    builder.add_box((-t, -t, -t), (x1 + t, y1 + t, 0), top=FLOOR, bottom=CEILING, sides=WALL, storey=0,
                    walkable_top=True)
    builder.add_box((-t, -t, height_m), (x1 + t, y1 + t, height_m + t), top=FLOOR, bottom=CEILING, sides=WALL,
                    storey=0)
    for lo, hi in (((-t, 0, 0), (0, y1, height_m)), ((x1, 0, 0), (x1 + t, y1, height_m)),
                   ((-t, -t, 0), (x1 + t, 0, height_m)), ((-t, y1, 0), (x1 + t, y1 + t, height_m))):
        builder.add_box(lo, hi, top=WALL, bottom=WALL, sides=WALL, storey=0)


def straight_walk(x0: float, x1: float, y: float, *, speed_mps: float = 1.0,
                  back: bool = False) -> Trajectory:
    """Head at 1.6 m walking along y = const from x0 to x1 (and back)."""
    x = np.arange(x0, x1 + 1e-9, 0.1)
    if back:
        x = np.concatenate([x, x[::-1][1:]])
    positions = np.c_[x, np.full_like(x, y), np.full_like(x, 1.6)]
    along = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))]
    return Trajectory(positions, along / speed_mps)


@pytest.fixture(scope="module")
def box_room() -> Scene:
    """10 × 6 × 3 m room with a 1 m cube on the floor: every inner surface is visible from the walk."""
    b = SceneBuilder()
    room(b, 10, 6)
    b.add_box((4, 4, 0), (5, 5, 1), top=OBSTACLE, bottom=OBSTACLE, sides=OBSTACLE, storey=0)
    return b.build(storeys=(StoreyTruth(0, 0.0, 3.0),), name="box room")


#: inner area of ``box_room`` seen from the walk: floor less the cube's footprint, ceiling, walls, cube
BOX_ROOM_AREA_M2 = (60 - 1) + 60 + 2 * (10 + 6) * 3 + 5


def split_room(transmit: float) -> Scene:
    """A 12 × 6 room cut at x = 6 by a full-height partition (glass when ``transmit`` > 0), a box beyond."""
    b = SceneBuilder()
    room(b, 12, 6)
    b.add_box((6, 0, 0), (6.05, 6, 3), top=WALL, bottom=WALL, sides=WALL, storey=0, transmit=transmit)
    b.add_box((9, 2, 0), (10, 4, 2), top=OBSTACLE, bottom=OBSTACLE, sides=OBSTACLE, storey=0)
    return b.build(storeys=(StoreyTruth(0, 0.0, 3.0),))


@pytest.fixture(scope="module")
def box_scan(box_room: Scene) -> SimulatedScan:
    return scan_scene(box_room, straight_walk(1, 9, 2, back=True), rng=np.random.default_rng(3),
                      points=60_000)


def head_at(trajectory: Trajectory, time_s: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(time_s, trajectory.time_s, trajectory.positions[:, k]) for k in range(3)], 1)


def plane_distance(scene: Scene, scan: SimulatedScan) -> np.ndarray:
    """Unsigned distance of each (non-ghost) point from the plane of its face."""
    normal = scene.face_normals()[scan.face]
    corner = scene.triangles[scan.face, 0]
    return np.abs(np.einsum("ij,ij->i", scan.xyz - corner, normal))


def test_exact_point_count_shuffled_and_deterministic(box_room: Scene, box_scan: SimulatedScan) -> None:
    assert len(box_scan) == 60_000
    assert not np.all(np.diff(box_scan.gps_time) >= 0)  # not in time (or any truth) order
    again = scan_scene(box_room, straight_walk(1, 9, 2, back=True), rng=np.random.default_rng(3),
                       points=60_000)
    np.testing.assert_array_equal(again.xyz, box_scan.xyz)


def test_truth_per_point_is_its_face_truth(box_room: Scene, box_scan: SimulatedScan) -> None:
    real = box_scan.face >= 0
    np.testing.assert_array_equal(box_scan.truth_class[real], box_room.face_class[box_scan.face[real]])
    np.testing.assert_array_equal(box_scan.truth_storey[real], box_room.face_storey[box_scan.face[real]])
    assert set(np.unique(box_scan.truth_class[real])) == {FLOOR, CEILING, WALL, OBSTACLE}


def test_points_lie_within_noise_of_their_face(box_room: Scene, box_scan: SimulatedScan) -> None:
    cfg = ScannerConfig()
    walk = straight_walk(1, 9, 2, back=True)
    clean = (box_scan.face >= 0) & ~box_scan.mixed_pixel
    range_m = np.linalg.norm(box_scan.xyz - head_at(walk, box_scan.gps_time), axis=1)[clean]
    dist = plane_distance(box_room, dataclasses.replace(box_scan, xyz=box_scan.xyz[clean],
                                                        face=box_scan.face[clean]))
    # along-beam noise grows with 1/cos but its projection on the normal shrinks with cos: a + b r bounds it
    assert np.all(dist <= 6 * (cfg.noise_base_m + cfg.noise_per_m * range_m))
    assert np.all(range_m >= cfg.min_range_m - 0.1) and np.all(range_m <= cfg.max_range_m + 0.2)


def test_mixed_pixels_present_but_rare() -> None:
    b = SceneBuilder()
    room(b, 10, 6)
    for x in (2.0, 4.0, 6.0, 8.0):  # columns in front of the walls give edges with range jumps
        b.add_box((x, 4.5, 0), (x + 0.4, 4.9, 3), top=WALL, bottom=WALL, sides=WALL, storey=0)
    scene = b.build(storeys=(StoreyTruth(0, 0.0, 3.0),))
    scan = scan_scene(scene, straight_walk(1, 9, 2), rng=np.random.default_rng(6), points=60_000,
                      config=NO_GHOSTS)
    assert 0 < scan.mixed_pixel.mean() < 0.02
    # a mixed point hangs in the air between two surfaces, off the plane of its (nearer) face
    mixed = scan.mixed_pixel
    dist = plane_distance(scene, dataclasses.replace(scan, xyz=scan.xyz[mixed], face=scan.face[mixed]))
    assert np.median(dist) > 0.05


@pytest.mark.parametrize("density", [100.0, 1000.0])
def test_density_within_20_percent_of_target(box_room: Scene, density: float) -> None:
    scan = scan_scene(box_room, straight_walk(1, 9, 2), rng=np.random.default_rng(5), density_per_m2=density,
                      config=NO_GHOSTS)
    assert abs(len(scan) / BOX_ROOM_AREA_M2 / density - 1) < 0.2
    assert abs(scan.seen_area_m2 / BOX_ROOM_AREA_M2 - 1) < 0.1
    assert scan.density_per_m2 == pytest.approx(len(scan) / scan.seen_area_m2)


def test_occluded_box_gets_no_points() -> None:
    scene = split_room(transmit=0.0)
    scan = scan_scene(scene, straight_walk(1, 5, 3), rng=np.random.default_rng(1), points=30_000,
                      config=NO_GHOSTS)
    assert not np.any(scan.truth_class == OBSTACLE)
    assert np.all(scan.xyz[:, 0] < 6.05 + 0.1)


def test_glass_lets_points_through() -> None:
    scene = split_room(transmit=0.8)
    scan = scan_scene(scene, straight_walk(1, 5, 3), rng=np.random.default_rng(1), points=60_000,
                      config=NO_GHOSTS)
    beyond = scan.xyz[:, 0] > 6.1
    assert beyond.mean() > 0.02
    assert np.count_nonzero(scan.truth_class == OBSTACLE) > 50


def test_noise_grows_with_range() -> None:
    """Signed distances from the face planes in a long hall, beams seen near and far (not grazing)."""
    b = SceneBuilder()
    room(b, 24, 4)
    scene = b.build(storeys=(StoreyTruth(0, 0.0, 3.0),))
    walk = straight_walk(1, 22, 2)
    scan = scan_scene(scene, walk, rng=np.random.default_rng(2), points=100_000, config=NO_GHOSTS)
    beam = scan.xyz - head_at(walk, scan.gps_time)
    range_m = np.linalg.norm(beam, axis=1)
    normal = scene.face_normals()[scan.face]
    cos_incidence = np.abs(np.einsum("ij,ij->i", normal, beam)) / range_m
    residual = np.einsum("ij,ij->i", scan.xyz - scene.triangles[scan.face, 0], normal)
    usable = ~scan.mixed_pixel & (cos_incidence > 0.5)
    near, far = residual[usable & (range_m < 3)], residual[usable & (range_m > 10)]
    assert len(near) > 1000 and len(far) > 100
    assert np.std(far) > 1.8 * np.std(near)


def test_ghost_people_are_unclassified() -> None:
    b = SceneBuilder()
    room(b, 30, 4)
    scene = b.build(storeys=(StoreyTruth(0, 0.0, 3.0),))
    walk = straight_walk(1, 29, 2, back=True)  # ~56 s, long enough for people 4-12 s behind or ahead
    cfg = ScannerConfig(ghost_people=3, ghost_lag_s=(4.0, 6.0))
    scan = scan_scene(scene, walk, rng=np.random.default_rng(4), points=80_000, config=cfg)
    ghost = scan.face < 0
    assert 0 < ghost.mean() < 0.1
    assert np.all(scan.truth_class[ghost] == UNCLASSIFIED)
    assert np.all(scan.truth_storey[ghost] == -1) and np.all(scan.truth_flight[ghost] == -1)
    assert np.all(scan.truth_class[~ghost] != UNCLASSIFIED)


def test_bad_budgets_are_refused(box_room: Scene) -> None:
    walk = straight_walk(1, 9, 2)
    with pytest.raises(InvalidConfig):
        scan_scene(box_room, walk, rng=np.random.default_rng(0), points=0)
    with pytest.raises(InvalidConfig):
        scan_scene(box_room, walk, rng=np.random.default_rng(0), points=10, density_per_m2=10.0)
    with pytest.raises(InvalidConfig):
        ScannerConfig(min_range_m=30.0)


def test_truth_file_round_trip(tmp_path, box_room: Scene, box_scan: SimulatedScan) -> None:
    flight = FlightTruth(0, "straight", 0, 1, 16, 0.175, 0.28, 1.1, 0.0, 2.8, 0.0, False,
                         np.array([[0, 0], [1, 0], [1, 4], [0, 4.0]]), np.array([0.5, -0.5, 0]),
                         np.array([0.5, 4.5, 2.8]))
    door = DoorTruth(np.array([5.0, 0.0, 0.0]), np.array([0.0, 1.0]), 0.9, 2.1, "none", 0)
    scene = dataclasses.replace(box_room, flights=(flight,), doors=(door,), family="corridor",
                                metadata={"seed": 7})
    walk = straight_walk(1, 9, 2, back=True)
    paths = write_simulated(box_scan, scene, walk, tmp_path / "room.laz")
    assert [p.name for p in paths] == ["room.laz", "room.traj.las", "room.truth.npz"]

    las = laspy.read(paths[0])
    assert las.header.point_format.id == 6 and len(las.points) == len(box_scan)
    np.testing.assert_allclose(las.header.scales, 0.001)
    np.testing.assert_array_equal(las.header.offsets, np.floor(box_scan.xyz.min(axis=0)))
    assert not np.any(las.classification)  # no truth in the input
    np.testing.assert_allclose(np.c_[las.x, las.y, las.z], box_scan.xyz, atol=6e-4)
    traj = laspy.read(paths[1])
    np.testing.assert_allclose(traj.gps_time, walk.time_s)

    truth = read_simulated_truth(paths[2])
    np.testing.assert_array_equal(truth.truth_class, box_scan.truth_class)
    np.testing.assert_array_equal(truth.storey, box_scan.truth_storey)
    np.testing.assert_array_equal(truth.face, box_scan.face)
    np.testing.assert_array_equal(truth.scene.faces, scene.faces)
    np.testing.assert_array_equal(truth.scene.face_class, scene.face_class)
    assert truth.scene.storeys == scene.storeys
    assert truth.scene.flights[0].stair_type == "straight" and truth.scene.flights[0].n_risers == 16
    np.testing.assert_array_equal(truth.scene.flights[0].footprint_xy, flight.footprint_xy)
    assert truth.scene.doors[0].width_m == 0.9 and truth.scene.metadata == {"seed": 7}
    assert truth.scene.family == "corridor" and truth.density_per_m2 == pytest.approx(box_scan.density_per_m2)

    # the keys app.evaluate reads: a perfect labelling scores 1 everywhere
    with np.load(paths[2], allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files}
    for key in ("class", "storey", "flight", "landing", "partial", "storey_floor_z", "storey_ceiling_z",
                "flight_type", "flight_footprint_xy", "door_centre_xyz", "scene_vertices", "metadata_json"):
        assert key in arrays
    report = evaluate_arrays(arrays["class"], arrays["storey"], arrays["storey_floor_z"], arrays)
    assert report.f1("floor") == 1.0 and report.f1("wall") == 1.0
    assert report.storeys_found == report.storeys_true == 1


def test_truth_file_needs_las_suffix(tmp_path, box_room: Scene, box_scan: SimulatedScan) -> None:
    with pytest.raises(InvalidConfig):
        write_simulated(box_scan, box_room, straight_walk(1, 9, 2), tmp_path / "room.xyz")
    assert not any(tmp_path.iterdir())

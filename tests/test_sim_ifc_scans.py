"""Scans of the three IFC models of real designs (``tests/data/ifc``), checked against the models.

Each model is scanned by the walking scanner like a building on site; the truth written beside the scan
must say what the model says (storey heights, the stair, the classes), and the doors of the FZK house must
be passable on the true geometry for the bodies they are wide enough for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.sim.ifc import scene_from_ifc
from app.sim.scene import CEILING, FLOOR, OBSTACLE, STAIR, WALL
from app.sim.simulate import simulate_scene
from app.sim.truth_io import SimulatedTruth, read_simulated_truth
from app.sim.walkgrid import WalkGrid

IFC = Path(__file__).parent / "data" / "ifc"
POINTS = 80_000
MODELS = ("AC20-FZK-Haus", "tested_sample_project", "IfcOpenHouse_IFC4")
#: the standing points either side of a door, off its centre along its normal [m]
DOOR_SIDE_M = 0.6


def _scan(name: str, out: Path) -> SimulatedTruth:
    result = simulate_scene(scene_from_ifc(IFC / f"{name}.ifc"), out / f"{name}.laz", points=POINTS, seed=3)
    assert result.n_points == POINTS
    assert all(p.exists() for p in result.paths)
    return read_simulated_truth(out / f"{name}.truth.npz")


@pytest.fixture(scope="module")
def scans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, SimulatedTruth]:
    out = tmp_path_factory.mktemp("ifc_scans")
    return {name: _scan(name, out) for name in MODELS}


def test_fzk_house_scan_holds_both_storeys_and_the_spiral_stair(scans) -> None:
    truth = scans["AC20-FZK-Haus"]
    floors = [s.floor_z_m for s in truth.scene.storeys]
    assert floors == pytest.approx([0.0, 2.7], abs=0.01)
    assert [f.stair_type for f in truth.scene.flights] == ["spiral"]
    # the walk climbs the stair: the attic floor and the stair itself are scanned
    assert np.count_nonzero((truth.storey == 1) & (truth.truth_class == FLOOR)) > 1000
    assert np.count_nonzero(truth.flight == 0) > 500
    assert set(np.unique(truth.truth_class)) >= {FLOOR, CEILING, WALL, STAIR, OBSTACLE}


def test_fzk_house_interior_doors_pass_a_person_and_a_firefighter(scans) -> None:
    scene = scans["AC20-FZK-Haus"].scene
    grid = WalkGrid.build(scene)
    interior = 0
    for door in scene.doors:
        side = np.r_[door.normal_xy, 0.0] * DOOR_SIDE_M
        ends = np.stack([door.centre_xyz + side, door.centre_xyz - side])
        # an outer door leads outside, where the model has no ground to stand on
        if (grid.spans_near(ends, horizontal_m=0.1, vertical_m=0.1) < 0).any():
            continue
        interior += 1
        for profile in ("person", "firefighter"):
            route = grid.route(ends[0], ends[1], profile)
            assert route.reachable, (door, profile, route.reason)
            assert route.length_m < 2 * DOOR_SIDE_M + 0.3
        # 0.885 m doors: too narrow for a 0.9 m wheelchair
        assert not grid.route(ends[0], ends[1], "wheelchair").reachable
    assert interior == 3


def test_revit_sample_project_scan(scans) -> None:
    truth = scans["tested_sample_project"]
    assert truth.scene.metadata["storey_elevations_m"] == pytest.approx([0.0, 3.0], abs=0.01)
    obstacle_faces = truth.scene.face_class == OBSTACLE
    assert obstacle_faces.any() and np.count_nonzero(truth.truth_class == OBSTACLE) > 500
    assert np.count_nonzero(truth.truth_class == FLOOR) > 1000


def test_ifc_open_house_scan(scans) -> None:
    truth = scans["IfcOpenHouse_IFC4"]
    assert [s.floor_z_m for s in truth.scene.storeys] == pytest.approx([0.0], abs=0.01)
    assert len(truth.scene.flights) == 1
    assert np.count_nonzero(truth.truth_class == FLOOR) > 1000
    assert np.count_nonzero(truth.truth_class == WALL) > 1000


@pytest.mark.parametrize("name", MODELS)
def test_every_point_lies_on_a_face_of_its_class(scans, name: str) -> None:
    truth = scans[name]
    real = (truth.face >= 0) & ~truth.mixed_pixel
    assert np.array_equal(truth.scene.face_class[truth.face[real]], truth.truth_class[real])

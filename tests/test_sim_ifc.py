"""Scenes from the three IFC sample models: classes, storeys, stairs and doors from the IFC truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ifcopenshell")
pytest.importorskip("trimesh")

from app.errors import InvalidConfig, NotFound  # noqa: E402
from app.sim.ifc import GLAZING_TRANSMIT, scene_from_ifc  # noqa: E402
from app.sim.raycast import RayCaster  # noqa: E402
from app.sim.scene import CEILING, FLOOR, OBSTACLE, STAIR, WALL, Scene  # noqa: E402

IFC_DIR = Path(__file__).parent / "data" / "ifc"


@pytest.fixture(scope="module")
def scenes() -> dict[str, Scene]:
    return {name: scene_from_ifc(IFC_DIR / f"{name}.ifc")
            for name in ("AC20-FZK-Haus", "tested_sample_project", "IfcOpenHouse_IFC4")}


def faces_where(scene: Scene, cls: int) -> np.ndarray:
    return scene.face_class == cls


def test_the_three_models_load(scenes: dict[str, Scene]) -> None:
    for scene in scenes.values():
        assert scene.family == "ifc" and len(scene.faces) > 100
        assert set(np.unique(scene.face_class)) <= {FLOOR, CEILING, WALL, STAIR, OBSTACLE}
        # walkable surfaces are floors and stairs, never walls or furniture
        assert set(np.unique(scene.face_class[scene.face_walkable])) <= {FLOOR, STAIR}
        assert not any(c in scene.metadata["elements_per_class"] for c in ("IfcDoor", "IfcWindow", "IfcSpace",
                                                                           "IfcSite", "IfcOpeningElement"))


def test_fzk_storeys(scenes: dict[str, Scene]) -> None:
    scene = scenes["AC20-FZK-Haus"]
    assert [s.floor_z_m for s in scene.storeys] == pytest.approx([0.0, 2.7])
    assert [s.name for s in scene.storeys] == ["Erdgeschoss", "Dachgeschoss"]
    assert scene.storeys[0].ceiling_z_m == pytest.approx(2.5, abs=0.01)  # underside of the 0.2 m slab
    floor = scene.face_class == FLOOR
    z = scene.triangles[:, :, 2].mean(axis=1)
    areas = scene.face_areas()
    ground, attic = floor & (np.abs(z) < 1e-6), floor & (np.abs(z - 2.7) < 1e-6)
    assert areas[ground].sum() > 100 and areas[attic].sum() > 90
    assert np.all(scene.face_storey[ground] == 0) and np.all(scene.face_storey[attic] == 1)
    assert np.all(scene.face_walkable[ground | attic])


def test_fzk_has_one_spiral_stair(scenes: dict[str, Scene]) -> None:
    scene = scenes["AC20-FZK-Haus"]
    assert len(scene.flights) == 1
    flight = scene.flights[0]
    assert flight.stair_type == "spiral"
    assert (flight.bottom_storey, flight.top_storey) == (0, 1)
    assert (flight.z_bottom_m, flight.z_top_m) == pytest.approx((0.0, 2.7))
    assert flight.n_risers == 15 and flight.riser_m == pytest.approx(0.18, abs=0.005)
    assert flight.turn_deg > 180
    stair = scene.face_class == STAIR
    assert np.all(scene.face_flight[stair] == 0) and np.all(scene.face_flight[~stair] == -1)
    assert scene.face_walkable[stair].any()


def test_fzk_doors_are_truth_not_mesh(scenes: dict[str, Scene]) -> None:
    scene = scenes["AC20-FZK-Haus"]
    assert len(scene.doors) == 5
    assert sorted(round(d.width_m, 3) for d in scene.doors) == [0.885, 0.885, 0.885, 1.01, 2.01]
    assert all(d.leaf == "none" and d.storey == 0 for d in scene.doors)
    assert all(d.centre_xyz[2] == pytest.approx(0.0) for d in scene.doors)
    # a ray through the middle of every doorway, across the wall, meets nothing: the leaf is not in the mesh
    centre = np.array([d.centre_xyz for d in scene.doors]) + [0.0, 0.0, 1.0]
    normal = np.array([np.r_[d.normal_xy, 0.0] for d in scene.doors])
    hits = RayCaster(scene).first_hits(centre - 0.5 * normal, normal, max_range_m=1.0)
    assert np.all(hits.face == -1)


def test_fzk_walls_slabs_roof_classes(scenes: dict[str, Scene]) -> None:
    scene = scenes["AC20-FZK-Haus"]
    normal_z = scene.face_normals()[:, 2]
    z = scene.triangles[:, :, 2].mean(axis=1)
    vertical = np.abs(normal_z) < 0.01
    areas = scene.face_areas()
    # ground-floor walls are vertical walls; what faces down under the roof is a sloped ceiling
    assert areas[vertical & (z < 2.4) & (scene.face_class == WALL)].sum() > 100
    roof_underside = (normal_z < -0.5) & (normal_z > -0.99) & (z > 3.0)  # also the arches of round windows
    ceiling_area = areas[roof_underside & (scene.face_class == CEILING)].sum()
    assert ceiling_area > 100 and ceiling_area > 0.95 * areas[roof_underside].sum()
    # the slab between the storeys: underside ceiling at 2.5 m
    slab_underside = (normal_z < -0.99) & (np.abs(z - 2.5) < 1e-6)
    assert np.all(scene.face_class[slab_underside] == CEILING)
    # railings are the only obstacles of the house
    assert scene.metadata["elements_per_class"]["IfcRailing"] == 2
    assert 0 < areas[scene.face_class == OBSTACLE].sum() < 10


def test_sample_project_levels_and_furniture(scenes: dict[str, Scene]) -> None:
    scene = scenes["tested_sample_project"]
    assert scene.metadata["storey_elevations_m"] == pytest.approx([0.0, 3.0])
    assert [s.name for s in scene.storeys] == ["Nivel 1", "Nivel 2"]
    # Nivel 2 sits at the underside of its 0.3 m slab: people stand on the slab top
    assert [s.floor_z_m for s in scene.storeys] == pytest.approx([0.0, 3.3])
    assert scene.metadata["elements_per_class"]["IfcFurnishingElement"] == 35
    obstacle = scene.face_class == OBSTACLE
    assert obstacle.sum() > 1000 and np.all(scene.face_storey[obstacle] == 0)
    assert not scene.flights
    glass = scene.face_transmit > 0
    assert glass.any() and np.all(scene.face_class[glass] == WALL)
    assert np.allclose(scene.face_transmit[glass], GLAZING_TRANSMIT)
    assert len(scene.doors) == 1 and scene.doors[0].width_m == pytest.approx(0.8)


def test_open_house_one_flight_in_metres(scenes: dict[str, Scene]) -> None:
    scene = scenes["IfcOpenHouse_IFC4"]
    assert scene.metadata["unit_scale"] == pytest.approx(0.001)
    extent = np.ptp(scene.vertices, axis=0)
    assert np.all(extent < 20) and extent[0] > 9  # geometry already in metres
    assert len(scene.flights) == 1
    flight = scene.flights[0]
    assert flight.stair_type == "straight" and flight.n_risers == 2
    assert flight.riser_m == pytest.approx(0.2) and flight.top_storey == 0 and flight.bottom_storey == -1
    assert len(scene.doors) == 1
    assert (scene.doors[0].width_m, scene.doors[0].height_m) == pytest.approx((1.0, 2.2))
    assert [s.floor_z_m for s in scene.storeys] == pytest.approx([0.0])


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(NotFound):
        scene_from_ifc(tmp_path / "missing.ifc")
    not_ifc = tmp_path / "model.ifc"
    not_ifc.write_text("this is not an IFC file\n")
    with pytest.raises(InvalidConfig):
        scene_from_ifc(not_ifc)

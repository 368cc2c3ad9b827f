"""Stair and ramp builders: steps, turns, headings, footprints and clearances of every stair type."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from app.errors import InvalidConfig
from app.sim.raycast import RayCaster
from app.sim.scene import FLOOR, STAIR, STAIR_TYPES, Scene, SceneBuilder
from app.sim.stairs import (
    HEADROOM_M,
    UPPER_SLAB_MAX_M,
    StairSpec,
    build_stair,
    layout_stair,
)

STEP_TYPES = tuple(t for t in STAIR_TYPES if t != "ramp")
TURN_DEG = {"straight": 0.0, "l_shaped": 90.0, "dog_leg": 180.0, "three_flight": 180.0}
FLIGHT = 7


@dataclass(frozen=True)
class Tread:
    """One walkable level of a stair: top height, area-weighted plan centroid, landing flag."""

    z_m: float
    centroid_xy: np.ndarray
    landing: bool


def treads(scene: Scene) -> list[Tread]:
    """Walkable STAIR surfaces grouped by height, bottom to top."""
    walk = scene.face_walkable & (scene.face_class == STAIR)
    tris = scene.triangles[walk]
    z_exact = tris[:, :, 2].mean(axis=1)
    z = np.round(z_exact, 4)
    area = scene.face_areas()[walk]
    centroid = tris[:, :, :2].mean(axis=1)
    out = []
    for level in np.unique(z):
        sel = z == level
        plan_centroid = (centroid[sel] * area[sel, None]).sum(0) / area[sel].sum()
        landing = bool(scene.face_landing[walk][sel].all())
        out.append(Tread(float(z_exact[sel].mean()), plan_centroid, landing))
    return out


def build(spec: StairSpec):
    builder = SceneBuilder()
    truth = build_stair(builder, spec, flight_index=FLIGHT, bottom_storey=2, top_storey=3)
    return builder.build(flights=(truth,)), truth


def angle_deg(v: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(v[1], v[0])))


def wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


@st.composite
def specs(draw, stair_type: str) -> StairSpec:
    z0 = draw(st.floats(-3.0, 10.0))
    low = {"three_flight": 2.0, "dog_leg": 1.5, "l_shaped": 1.5, "winder": 2.4, "ramp": 0.1}.get(stair_type,
                                                                                                   1.0)
    height = draw(st.floats(low, 1.5 if stair_type == "ramp" else 4.2))
    return StairSpec(
        stair_type, origin_xy=(draw(st.floats(-50, 50)), draw(st.floats(-50, 50))),
        heading_deg=draw(st.floats(-360.0, 360.0)), z_bottom_m=z0, z_top_m=z0 + height,
        width_m=draw(st.floats(0.8, 1.4)), going_m=draw(st.floats(0.22, 0.32)),
        turn=draw(st.sampled_from(["left", "right"])), open_risers=draw(st.booleans()),
        diameter_m=draw(st.floats(1.6, 2.6)), ramp_slope=1 / draw(st.floats(12.0, 20.0)),
        railing=draw(st.booleans()), stringers=draw(st.booleans()),
        winder_turn_deg=draw(st.sampled_from([90.0, 180.0])))


def check_common(scene: Scene, truth, spec: StairSpec) -> None:
    """Truth per face, footprint, layout agreement, standing points."""
    assert (scene.face_flight == FLIGHT).all()
    assert (scene.face_storey == 2).all() and not scene.face_partial.any()
    layout = layout_stair(spec)
    np.testing.assert_allclose(layout.footprint_xy, truth.footprint_xy)
    np.testing.assert_allclose(layout.bottom_xyz, truth.bottom_xyz)
    np.testing.assert_allclose(layout.top_xyz, truth.top_xyz)
    assert truth.bottom_xyz[2] == spec.z_bottom_m and truth.top_xyz[2] == spec.z_top_m
    assert truth.index == FLIGHT and truth.stair_type == spec.stair_type
    footprint = shapely.Polygon(truth.footprint_xy).buffer(1e-3)
    stair = scene.face_class == STAIR
    if spec.stair_type == "ramp":
        stair = scene.face_class == FLOOR
    centroids = scene.triangles[stair].mean(axis=1)
    assert shapely.contains_xy(footprint, centroids[:, 0], centroids[:, 1]).all()
    if spec.stair_type in ("spiral", "ramp"):
        return  # their standing points lie on the ramp's level ends and under the spiral's last turn
    for point in (truth.bottom_xyz, truth.top_xyz):  # standing points lie off the stair
        assert not shapely.Polygon(truth.footprint_xy).buffer(-0.05).contains(shapely.Point(point[:2]))


def check_steps(scene: Scene, truth, spec: StairSpec) -> list[Tread]:
    """Tread heights climb by the truth riser from one riser above the bottom to one below the top."""
    assert 0.14 <= truth.riser_m <= 0.21
    assert 0.22 - 1e-9 <= truth.going_m <= 0.32 + 1e-9
    assert truth.riser_m * truth.n_risers == pytest.approx(spec.z_top_m - spec.z_bottom_m)
    levels = treads(scene)
    z = np.array([t.z_m for t in levels])
    assert len(z) == truth.n_risers - 1
    np.testing.assert_allclose(np.diff(z), truth.riser_m, atol=1e-3)
    assert z[0] - spec.z_bottom_m == pytest.approx(truth.riser_m, abs=1e-3)
    assert spec.z_top_m - z[-1] == pytest.approx(truth.riser_m, abs=1e-3)
    return levels


def check_clear_above(scene: Scene, levels: list[Tread]) -> None:
    """A ray down from 2 m above each tread's middle meets that tread first."""
    origins = np.array([[*t.centroid_xy, t.z_m + HEADROOM_M] for t in levels])
    hits = RayCaster(scene).first_hits(origins, np.tile([0.0, 0.0, -1.0], (len(levels), 1)))
    np.testing.assert_allclose(hits.distance_m, HEADROOM_M, atol=1e-6)
    assert scene.face_walkable[hits.face].all()


def check_risers(scene: Scene, truth, levels: list[Tread]) -> None:
    """Between consecutive treads, at mid-riser height: closed stairs meet a riser, open ones pass under."""
    start = np.array([truth.bottom_xyz] + [[*t.centroid_xy, t.z_m] for t in levels])
    a, b = start[:-1], start[1:]
    d = np.c_[b[:, :2] - a[:, :2], np.zeros(len(a))]
    reach = np.linalg.norm(d, axis=1)
    origins = np.c_[a[:, :2], b[:, 2] - truth.riser_m / 2]
    ray, face, dist = RayCaster(scene).all_hits(origins, d / reach[:, None])
    hit = (scene.face_class[face] == STAIR) & (dist < reach[ray])
    met = np.zeros(len(a), bool)
    met[ray[hit]] = True
    if truth.open_risers:
        assert not met.any()
    else:
        assert met.all()


@pytest.mark.parametrize("stair_type", STEP_TYPES)
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_steps_turns_and_clearances(stair_type: str, data) -> None:
    spec = data.draw(specs(stair_type))
    scene, truth = build(spec)
    check_common(scene, truth, spec)
    levels = check_steps(scene, truth, spec)
    check_clear_above(scene, levels)
    check_risers(scene, truth, levels)
    first, last = levels[0].centroid_xy, levels[-1].centroid_xy
    sign = 1.0 if spec.turn == "left" else -1.0
    if stair_type != "spiral":
        # every other stair starts with a straight tread along the heading
        assert abs(wrap_deg(angle_deg(first - truth.bottom_xyz[:2]) - spec.heading_deg)) < 5.0
        turn = wrap_deg(angle_deg(truth.top_xyz[:2] - last) - angle_deg(first - truth.bottom_xyz[:2]))
        expected = spec.winder_turn_deg if stair_type == "winder" else TURN_DEG[stair_type]
        assert truth.turn_deg == expected
        if expected == 180.0:
            assert abs(abs(turn) - 180.0) < 5.0
        else:
            assert turn == pytest.approx(sign * expected, abs=5.0)
    landings = [t for t in levels if t.landing]
    assert len(landings) == {"l_shaped": 1, "dog_leg": 1, "three_flight": 2}.get(stair_type, 0)


@settings(max_examples=10, deadline=None)
@given(spec=specs("spiral"))
def test_spiral_treads_turn_round_the_centre_with_headroom_under_the_upper_slab(spec: StairSpec) -> None:
    scene, truth = build(spec)
    levels = treads(scene)
    centre = truth.footprint_xy.mean(axis=0)
    azimuth = np.unwrap(np.radians([angle_deg(t.centroid_xy - centre) for t in levels]))
    step = np.diff(np.degrees(azimuth))
    sign = 1.0 if spec.turn == "left" else -1.0
    assert (sign * step > 0).all()
    np.testing.assert_allclose(step, step.mean(), atol=1e-4)
    turned_deg = sign * (np.degrees(azimuth[-1] - azimuth[0]) + step.mean())
    assert turned_deg == pytest.approx(truth.turn_deg, abs=1e-3)
    # the going on the walking line (2/3 of the radius) is the truth going
    walk_radius = spec.diameter_m / 3
    assert np.radians(abs(step.mean())) * walk_radius == pytest.approx(truth.going_m, abs=1e-5)
    # wherever the upper slab is not cut away, a slab as thick as UPPER_SLAB_MAX_M leaves 2 m over the tread
    opening = shapely.Polygon(layout_stair(spec).top_opening_xy)
    assert opening.is_valid
    for t in levels:
        if not opening.contains(shapely.Point(t.centroid_xy)):
            assert spec.z_top_m - UPPER_SLAB_MAX_M - t.z_m >= HEADROOM_M
    # the entry keeps the headroom too
    up = RayCaster(scene).first_hits(truth.bottom_xyz[None], np.array([[0.0, 0.0, 1.0]]))
    assert up.distance_m[0] >= HEADROOM_M


@settings(max_examples=10, deadline=None)
@given(spec=specs("ramp"))
def test_ramp_slope_and_level_ends(spec: StairSpec) -> None:
    scene, truth = build(spec)
    check_common(scene, truth, spec)
    assert (truth.n_risers, truth.riser_m, truth.going_m, truth.turn_deg) == (0, 0.0, 0.0, 0.0)
    assert not (scene.face_class == STAIR).any()
    walk = scene.face_walkable
    assert (scene.face_class[walk] == FLOOR).all()
    nz = scene.face_normals()[walk, 2]
    sloped = nz < 1 - 1e-9
    slope = np.sqrt(1 - nz[sloped] ** 2) / nz[sloped]
    assert ((slope >= 1 / 20 - 1e-9) & (slope <= 1 / 12 + 1e-9)).all()
    np.testing.assert_allclose(slope, spec.ramp_slope, rtol=1e-9)
    level = scene.triangles[walk][~sloped]
    np.testing.assert_allclose(level[:, :, 2], spec.z_top_m)
    assert scene.face_landing[walk][~sloped].all() and not scene.face_landing[walk][sloped].any()
    # along the walking line the surface rises steadily from the bottom to the top standing point
    t = np.linspace(0.0, 1.0, 50)[:, None]
    xy = truth.bottom_xyz[:2] + t * (truth.top_xyz[:2] - truth.bottom_xyz[:2])
    hits = RayCaster(scene).first_hits(np.c_[xy, np.full(len(xy), spec.z_top_m + 1.0)],
                                       np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    on = np.isfinite(hits.distance_m)
    surface = spec.z_top_m + 1.0 - hits.distance_m[on]
    assert (np.diff(surface) >= -1e-9).all() and surface[-1] == pytest.approx(spec.z_top_m)


def test_right_turn_mirrors_left_turn() -> None:
    left = StairSpec("l_shaped", (0.0, 0.0), 0.0, 0.0, 3.0, 1.0)
    right = StairSpec("l_shaped", (0.0, 0.0), 0.0, 0.0, 3.0, 1.0, turn="right")
    a, b = layout_stair(left), layout_stair(right)
    np.testing.assert_allclose(b.top_xyz, a.top_xyz * [1, -1, 1])
    scene, _ = build(right)
    normals = scene.face_normals()
    top = scene.face_walkable
    assert (normals[top, 2] > 0.99).all()  # mirrored triangles still face outwards


def test_spiral_opening_leaves_the_exit_sector_to_the_upper_slab() -> None:
    spec = StairSpec("spiral", (0.0, 0.0), 0.0, 0.0, 3.0, 1.0, diameter_m=2.0)
    layout = layout_stair(spec)
    opening = shapely.Polygon(layout.top_opening_xy)
    footprint = shapely.Polygon(layout.footprint_xy)
    assert opening.is_valid and opening.area < footprint.area
    assert not opening.contains(shapely.Point(layout.top_xyz[:2]))


@pytest.mark.parametrize(("stair_type", "height_m", "extra"), [
    ("straight", 5.0, {}),  # more than 22 risers in one run
    ("straight", 0.3, {}),  # fewer than 3 risers
    ("dog_leg", 0.8, {}),  # two runs of 3 risers need at least 0.84 m
    ("three_flight", 1.2, {}),  # three runs of 3 risers need at least 1.26 m
    ("ramp", 1.0, {"ramp_slope": 1 / 8}),
    ("winder", 3.0, {"winder_turn_deg": 45.0}),
    ("straight", 3.0, {"going_m": 0.4}),
    ("curved", 3.0, {}),
])
def test_impossible_specs_raise_invalid_config(stair_type: str, height_m: float, extra: dict) -> None:
    spec = StairSpec(stair_type, (0.0, 0.0), 0.0, 1.0, 1.0 + height_m, 1.0, **extra)
    with pytest.raises(InvalidConfig):
        layout_stair(spec)
    with pytest.raises(ValueError):  # InvalidConfig is a ValueError too
        build_stair(SceneBuilder(), spec, flight_index=0, bottom_storey=0, top_storey=1)


@pytest.mark.parametrize("width_m", [0.8, 0.83, 1.0, 1.4])
@pytest.mark.parametrize("winder_turn_deg", [90.0, 180.0])
def test_winders_keep_a_legal_going_on_the_walking_line(width_m: float, winder_turn_deg: float) -> None:
    spec = StairSpec("winder", (0.0, 0.0), 0.0, 0.0, 3.0, width_m, going_m=0.25,
                     winder_turn_deg=winder_turn_deg)
    scene, truth = build(spec)
    half = width_m / 2
    # the walking line in the local frame: along y = 0, round the winders' pivot at half the width, then
    # along the second run; the pivot lies one width inside the footprint's far edge
    pivot = np.array([truth.footprint_xy[:, 0].max() - width_m, half])
    step_m = 0.002
    x = np.arange(step_m / 2, pivot[0], step_m)
    before = np.c_[x, np.zeros(len(x))]
    turn = np.radians(winder_turn_deg)
    arc = -np.pi / 2 + np.arange(0.0, turn, step_m / half)
    around = pivot + half * np.c_[np.cos(arc), np.sin(arc)]
    exit_dir = np.array([0.0, 1.0]) if winder_turn_deg == 90.0 else np.array([-1.0, 0.0])
    exit_start = pivot + half * np.array([np.cos(-np.pi / 2 + turn), np.sin(-np.pi / 2 + turn)])
    reach = np.linalg.norm(truth.top_xyz[:2] - exit_start) - 0.6 - step_m
    after = exit_start + np.arange(0.0, reach, step_m)[:, None] * exit_dir
    line = np.vstack([before, around, after])
    hits = RayCaster(scene).first_hits(np.c_[line, np.full(len(line), 10.0)],
                                       np.tile([0.0, 0.0, -1.0], (len(line), 1)))
    assert np.isfinite(hits.distance_m).all()
    height = 10.0 - hits.distance_m
    walked = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))]
    nosing = walked[1:][np.diff(height) > truth.riser_m / 2]
    assert len(nosing) == truth.n_risers - 2  # every riser but the first (at x = 0) and the last
    goings = np.diff(nosing)  # every tread but the first and the last, winders included
    assert (goings >= 0.22 - 0.005).all() and (goings <= 0.32 + 0.005).all()


@pytest.mark.parametrize("stringers", [True, False])
def test_closed_stair_soffit(stringers: bool) -> None:
    spec = StairSpec("straight", (2.0, 1.0), 40.0, 0.0, 3.0, 1.0, stringers=stringers, railing=False)
    scene, truth = build(spec)
    levels = treads(scene)[2:-1]
    origins = np.array([[*t.centroid_xy, 0.01] for t in levels])
    hits = RayCaster(scene).first_hits(origins, np.tile([0.0, 0.0, 1.0], (len(levels), 1)))
    assert (scene.face_class[hits.face] == STAIR).all()
    nz = scene.face_normals()[hits.face, 2]
    if stringers:  # a soffit parallel to the pitch line
        slope = np.sqrt(1 - nz**2) / -nz
        np.testing.assert_allclose(slope, truth.riser_m / truth.going_m, rtol=1e-6)
    else:  # the stepped underside of each block
        np.testing.assert_allclose(nz, -1.0)

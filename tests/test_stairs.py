"""Stair flights from hand-built staircases sampled into leaves (tiny scenes, real normals)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

from app.config import StairConfig
from app.enrich.normals import classify_orientation, leaf_normals
from app.enrich.stair_filters import local_slope, vertical_response
from app.enrich.stair_fit import fit_steps, prune_lines, robust_plane
from app.enrich.stairs import detect_stairs
from app.errors import InvalidConfig
from app.octree.build import build_full_leaves, frame_for
from app.octree.neighbours import full_face_neighbours

LEAF = 0.05
SPACING = 0.02  # point grid on every surface
FLOOR, STAIR, OTHER = 0, 1, 2


@dataclass(frozen=True)
class FakeStorey:
    number: int
    floor_z_m: float
    ceiling_z_m: float
    landing: bool = False
    area_m2: float = 50.0


def _rect_h(x0, x1, y0, y1, z):
    x, y = np.meshgrid(np.arange(x0, x1, SPACING), np.arange(y0, y1, SPACING), indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])


def _rect_v_x(x, y0, y1, z0, z1):
    """Vertical rectangle in the plane x = const."""
    y, z = np.meshgrid(np.arange(y0, y1, SPACING), np.arange(z0, z1, SPACING), indexing="ij")
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


class Scene:
    """Points in a run/across frame (run along +s, ascending), later turned to the flight's direction."""

    def __init__(self):
        self.parts: list[tuple[np.ndarray, int]] = []

    def add(self, pts: np.ndarray, label: int) -> None:
        self.parts.append((pts, label))

    def flight(self, *, s0, a0, n_risers, riser, tread, width, z0=0.0, open_risers=False, sign=1):
        """Treads and risers; ``sign=-1`` builds it ascending towards -s from s0."""
        for k in range(1, n_risers + 1):
            s_riser = s0 + sign * (k - 1) * tread
            z_lo, z_hi = z0 + (k - 1) * riser, z0 + k * riser
            if not open_risers:
                self.add(_rect_v_x(s_riser, a0, a0 + width, z_lo, z_hi), STAIR)
            else:  # a thin tread has a 4 cm front face and an underside
                self.add(_rect_v_x(s_riser, a0, a0 + width, z_hi - 0.04, z_hi), STAIR)
            if k < n_risers:
                lo, hi = sorted((s_riser, s_riser + sign * tread))
                self.add(_rect_h(lo, hi, a0, a0 + width, z_hi), STAIR)
                if open_risers:
                    self.add(_rect_h(lo, hi, a0, a0 + width, z_hi - 0.04), STAIR)

    def points(self, direction: str, noise_m: float = 0.0, seed: int = 0):
        pts = np.concatenate([p for p, _ in self.parts])
        labels = np.concatenate([np.full(len(p), lab) for p, lab in self.parts])
        s, a, z = pts.T
        axis_sign = {"+x": (0, 1), "-x": (0, -1), "+y": (1, 1), "-y": (1, -1)}[direction]
        run = s * axis_sign[1] + 20.0
        xy = (run, a + 5.0) if axis_sign[0] == 0 else (a + 5.0, run)
        xyz = np.column_stack([xy[0], xy[1], z])
        xyz += np.random.default_rng(seed).normal(0.0, noise_m, xyz.shape) if noise_m else 0.0
        return xyz, labels


def _leaves(xyz: np.ndarray, labels: np.ndarray):
    """Leaves with real normals; a leaf is floor/stair by the majority label of its points."""
    frame = frame_for(xyz.min(0) - 0.5, xyz.max(0) + 0.5, leaf_size_m=LEAF, max_depth=21)
    full, point_leaf = build_full_leaves(xyz, frame, min_points_per_leaf=1)
    neighbours = full_face_neighbours(full.codes)
    normals, planarity = leaf_normals(full.counts, full.sum_xyz, full.sum_outer, neighbours)
    orientation = classify_orientation(normals, planarity > 0, horizontal_tolerance_deg=20,
                                       vertical_tolerance_deg=20)
    votes = np.zeros((len(full), 3), np.int64)
    np.add.at(votes, (point_leaf, labels), 1)
    return frame, full.ijk, orientation, votes.argmax(1)


def _run(scene: Scene, direction: str, floors_z: list[float], *, noise_m=0.0, cfg=None):
    xyz, labels = scene.points(direction, noise_m)
    frame, ijk, orientation, leaf_label = _leaves(xyz, labels)
    storeys = tuple(FakeStorey(i, z, z + 2.7) for i, z in enumerate(floors_z))
    result = detect_stairs(ijk, orientation, np.zeros(len(ijk), np.int16), storeys, leaf_label != FLOOR,
                           leaf_size_m=LEAF, origin_m=frame.origin, cfg=cfg or StairConfig())
    return result, leaf_label


def _floors(scene: Scene, s_lo, s_hi, a0, a1, z, hole=None):
    for lo, hi in ([(s_lo, s_hi)] if hole is None else [(s_lo, hole[0]), (hole[1], s_hi)]):
        if hi > lo:
            scene.add(_rect_h(lo, hi, a0, a1, z), FLOOR)


def _straight(n_risers=9, riser=0.175, tread=0.27, width=1.1, open_risers=False, clutter=True):
    scene = Scene()
    run = (n_risers - 1) * tread
    _floors(scene, -1.5, 0.0, -0.5, width + 0.5, 0.0)
    _floors(scene, run, run + 1.5, -0.5, width + 0.5, n_risers * riser)
    scene.flight(s0=0.0, a0=0.0, n_risers=n_risers, riser=riser, tread=tread, width=width,
                 open_risers=open_risers)
    if clutter:  # a table beside the flight: flat, must not become stair
        scene.add(_rect_h(-1.4, -0.4, width + 0.6, width + 1.6, 0.75), OTHER)
        _floors(scene, -1.5, 0.0, width + 0.5, width + 2.0, 0.0)
    return scene, n_risers * riser


def _f1(is_stair, leaf_label):
    truth = leaf_label == STAIR
    tp = (is_stair & truth).sum()
    return 2 * tp / max(is_stair.sum() + truth.sum(), 1)


@pytest.mark.parametrize("open_risers", [False, True])
@pytest.mark.parametrize("direction", ["+x", "-x", "+y", "-y"])
def test_single_flight_every_direction(direction, open_risers):
    scene, height = _straight(open_risers=open_risers)
    result, leaf_label = _run(scene, direction, [0.0, height], noise_m=0.005)
    assert len(result.flights) == 1
    f = result.flights[0]
    assert f.direction == direction
    assert f.riser_m == pytest.approx(0.175, abs=0.01)
    assert f.tread_m == pytest.approx(0.27, abs=0.015)
    assert f.n_risers == 9
    assert f.width_m == pytest.approx(1.1, abs=0.1)
    assert f.bottom_z_m == pytest.approx(0.0, abs=1e-9) and f.top_z_m == pytest.approx(height, abs=1e-9)
    assert (f.bottom_storey, f.top_storey) == (0, 1)
    assert f.pitch_deg == pytest.approx(math.degrees(math.atan(0.175 / 0.27)), abs=2.0)
    x0, y0, x1, y1 = f.footprint_m
    run_len = x1 - x0 if direction[1] == "x" else y1 - y0
    assert run_len == pytest.approx(8 * 0.27, abs=0.1)
    assert _f1(result.is_stair, leaf_label) >= 0.9
    assert not result.is_stair[leaf_label == OTHER].any()  # the table


@pytest.mark.parametrize("riser, tread", [(0.15, 0.30), (0.20, 0.22), (0.13, 0.33)])
def test_dimensions_follow_the_geometry(riser, tread):
    scene, height = _straight(n_risers=10, riser=riser, tread=tread, clutter=False)
    result, _ = _run(scene, "+x", [0.0, height], noise_m=0.01)
    assert len(result.flights) == 1
    f = result.flights[0]
    assert f.riser_m == pytest.approx(riser, abs=0.01)
    assert f.tread_m == pytest.approx(tread, abs=0.015)
    assert f.n_risers == 10


def _u_turn(open_risers=False, landing_available=True):
    """Flight 1 up +s, a landing, flight 2 up -s beside it (a U-turn); storey height 18 risers."""
    scene = Scene()
    n, r, t, w, gap = 9, 0.17, 0.27, 1.0, 0.1
    run = (n - 1) * t
    _floors(scene, -1.5, 0.0, -0.3, 2 * w + gap + 0.3, 0.0)
    scene.flight(s0=0.0, a0=0.0, n_risers=n, riser=r, tread=t, width=w, open_risers=open_risers)
    scene.add(_rect_h(run, run + 1.2, 0.0, 2 * w + gap, n * r), STAIR if landing_available else FLOOR)
    scene.flight(s0=run, a0=w + gap, n_risers=n, riser=r, tread=t, width=w, z0=n * r, sign=-1,
                 open_risers=open_risers)
    _floors(scene, -1.5, 0.0, w + gap, 2 * w + gap + 0.3, 2 * n * r)
    return scene, 2 * n * r, n * r


@pytest.mark.parametrize("open_risers", [False, True])
def test_u_turn_with_landing(open_risers):
    scene, height, mid = _u_turn(open_risers)
    result, leaf_label = _run(scene, "+y", [0.0, height], noise_m=0.005)
    dirs = sorted(f.direction for f in result.flights)
    assert dirs == ["+y", "-y"]
    low, high = sorted(result.flights, key=lambda f: f.bottom_z_m)
    assert low.direction == "+y" and low.bottom_storey == 0 and low.top_z_m == pytest.approx(mid, abs=0.03)
    assert high.bottom_z_m == pytest.approx(mid, abs=0.03) and high.top_z_m == pytest.approx(height, abs=1e-9)
    assert high.top_storey == 1
    assert len(result.landings) == 1
    landing = result.landings[0]
    assert landing.z_m == pytest.approx(mid, abs=0.03)
    assert set(landing.flights) == {0, 1}
    assert _f1(result.is_stair, leaf_label) >= 0.9


def test_landing_the_storey_stage_took_for_a_floor_is_claimed_back():
    scene, height, mid = _u_turn(landing_available=False)
    storeys = [FakeStorey(0, 0.0, 2.7), FakeStorey(1, mid, 2.0, landing=True), FakeStorey(2, height, 2.7)]
    xyz, labels = scene.points("-x", 0.005)
    frame, ijk, orientation, leaf_label = _leaves(xyz, labels)
    result = detect_stairs(ijk, orientation, np.zeros(len(ijk), np.int16), tuple(storeys),
                           leaf_label != FLOOR, leaf_size_m=LEAF, origin_m=frame.origin, cfg=StairConfig())
    ends = sorted((f.bottom_storey, f.top_storey) for f in result.flights)
    assert ends == [(0, 1), (1, 2)]
    assert len(result.landings) == 1 and set(result.landings[0].flights) == {0, 1}
    assert result.landings[0].z_m == pytest.approx(mid, abs=0.03)
    z = frame.origin[2] + (ijk[:, 2] + 0.5) * LEAF
    landing_leaves = (leaf_label == FLOOR) & (np.abs(z - mid) < 0.05)
    assert result.is_stair[landing_leaves].mean() > 0.8
    assert not result.is_stair[(leaf_label == FLOOR) & (z < 0.1)].any()  # the real floors stay floor


@pytest.mark.parametrize("riser, tread", [(0.30, 0.19), (0.06, 0.40)])
def test_too_steep_or_too_flat_is_rejected(riser, tread):
    scene, height = _straight(n_risers=9, riser=riser, tread=tread, clutter=False)
    result, _ = _run(scene, "+x", [0.0, height])
    assert result.flights == ()
    assert not result.is_stair.any()


def test_smooth_ramp_with_horizontal_leaves_is_rejected():
    """A 25 degree ramp whose leaves a lax normal tolerance calls horizontal: no steps, not a stair."""
    scene = Scene()
    s, a = np.meshgrid(np.arange(0, 3, SPACING), np.arange(0, 1.2, SPACING), indexing="ij")
    scene.add(np.column_stack([s.ravel(), a.ravel(), math.tan(math.radians(25)) * s.ravel()]), OTHER)
    xyz, labels = scene.points("+x")
    frame, ijk, _, leaf_label = _leaves(xyz, labels)
    orientation = np.ones(len(ijk), np.int8)  # claim every leaf horizontal
    result = detect_stairs(ijk, orientation, np.zeros(len(ijk), np.int16), (FakeStorey(0, 0.0, 2.7),),
                           np.ones(len(ijk), bool), leaf_size_m=LEAF, origin_m=frame.origin,
                           cfg=StairConfig())
    assert result.flights == ()


def test_flat_table_is_not_a_stair():
    scene = Scene()
    _floors(scene, 0, 4, 0, 4, 0.0)
    scene.add(_rect_h(1.0, 3.0, 1.0, 2.5, 0.75), OTHER)
    scene.add(_rect_h(1.0, 2.0, 3.0, 3.5, 0.45), OTHER)  # a bench
    result, _ = _run(scene, "+x", [0.0, 3.0])
    assert result.flights == () and not result.is_stair.any()


def test_narrow_flight_is_rejected_and_min_width_is_the_threshold():
    scene, height = _straight(width=0.6, clutter=False)
    result, _ = _run(scene, "+y", [0.0, height])
    assert result.flights == ()
    lax = dataclasses.replace(StairConfig(), min_width_m=0.5)
    result, _ = _run(scene, "+y", [0.0, height], cfg=lax)
    assert len(result.flights) == 1 and result.flights[0].width_m == pytest.approx(0.6, abs=0.1)


def test_no_storeys_and_nothing_available():
    scene, height = _straight(clutter=False)
    xyz, labels = scene.points("+x")
    frame, ijk, orientation, _ = _leaves(xyz, labels)
    n = len(ijk)
    result = detect_stairs(ijk, orientation, np.zeros(n, np.int16), (), np.ones(n, bool), leaf_size_m=LEAF,
                           origin_m=frame.origin, cfg=StairConfig())
    assert len(result.flights) == 1 and result.flights[0].bottom_storey == -1
    result = detect_stairs(ijk, orientation, np.zeros(n, np.int16), (), np.zeros(n, bool), leaf_size_m=LEAF,
                           origin_m=frame.origin, cfg=StairConfig())
    assert result.flights == () and result.responses == {}


def test_bad_input_raises():
    with pytest.raises(ValueError):
        detect_stairs(np.zeros((3, 3), np.int32), np.zeros(2, np.int8), np.zeros(3, np.int16), (),
                      np.ones(3, bool), leaf_size_m=LEAF, origin_m=np.zeros(3), cfg=StairConfig())
    with pytest.raises(InvalidConfig):
        detect_stairs(np.zeros((3, 3), np.int32), np.zeros(3, np.int8), np.zeros(3, np.int16), (),
                      np.ones(3, bool), leaf_size_m=LEAF, origin_m=np.zeros(3),
                      cfg=dataclasses.replace(StairConfig(), max_tread_m=0.1))


# --- building blocks against simple references -------------------------------------------------------------


def test_fit_steps_recovers_tread_riser_and_phase():
    rng = np.random.default_rng(3)
    for _ in range(20):
        tread, riser, phase = rng.uniform(0.2, 0.35), rng.uniform(0.12, 0.21), rng.uniform(0, 0.2)
        s = np.arange(0.025, 10 * tread, 0.05)
        z = 1.0 + riser * np.floor((s - phase) / tread) + rng.normal(0, 0.01, s.size)
        st = fit_steps(s, z, np.ones_like(s), min_tread_m=0.1, max_tread_m=0.45, step_m=0.005)
        assert st.tread_m == pytest.approx(tread, abs=0.01)
        assert st.riser_m == pytest.approx(riser, abs=0.01)


def test_local_slope_matches_a_plane_next_to_gaps():
    i, j = np.meshgrid(np.arange(30), np.arange(40), indexing="ij")
    z = 2.0 + 0.7 * i * LEAF - 0.2 * j * LEAF
    z[:, 12:] = np.nan  # one-sided windows near the gap
    sx, sy = local_slope(z, sigma_cells=3.0, leaf_size_m=LEAF)
    ok = np.isfinite(sx)
    assert ok[:, :12].all() and not ok[:, 12 + 10:].any()  # beyond the window radius nothing is known
    np.testing.assert_allclose(sx[ok], 0.7, atol=1e-9)
    np.testing.assert_allclose(sy[ok], -0.2, atol=1e-9)


def test_vertical_response_needs_three_teeth_and_is_phase_free():
    hist = np.zeros((60, 20))
    hist[[10, 16, 22, 28], 5:15] = 4.0  # four risers 6 cells apart, along x
    along = vertical_response(hist, run_axis=0, periods_cells=range(4, 9), width_cells=10)
    across = vertical_response(hist, run_axis=1, periods_cells=range(4, 9), width_cells=10)
    assert along[12:27, 10].min() > 0.8 and across.max() < 0.2
    single = np.zeros((60, 20))
    single[20, 5:15] = 4.0  # one vertical face scores a third, a solid block nothing
    assert vertical_response(single, run_axis=0, periods_cells=range(4, 9), width_cells=10).max() < 0.34
    block = np.zeros((60, 20))
    block[5:55, 5:15] = 4.0
    assert vertical_response(block, run_axis=0, periods_cells=range(4, 9), width_cells=10)[25:35].max() < 1e-9


def test_robust_plane_and_pruning():
    rng = np.random.default_rng(0)
    i, j = rng.uniform(0, 20, 200), rng.uniform(0, 10, 200)
    z = 0.03 * i + 0.001 * j + rng.normal(0, 0.01, 200)
    z[:15] += 0.9  # a handrail
    plane, inliers = robust_plane(i, j, z, min_sigma_m=0.005)
    assert plane.coef[1] == pytest.approx(0.03, abs=0.002) and not inliers[:15].any()
    region = np.zeros((10, 10), bool)
    region[2:8, 2:8] = True
    region[8:, 4] = True  # a spur
    assert prune_lines(region, min_line_fill=0.5).sum() == 36


# --- synthetic buildings with ground truth (truth is read here only, never by the stage) --------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", ["minus_y_landing", "open_risers_landing"])
def test_synthetic_building_flights_detected(name):
    from app.config import PipelineConfig
    from app.constants import LeafClass
    from app.enrich import storeys as storey_stage
    from app.enrich import walls as wall_stage
    from app.octree.build import build_octree
    from app.synth import SUITE, generate

    cfg = PipelineConfig()
    scan = generate(SUITE[name])
    # the model's own rotation stands in for the alignment stage: this test is about stairs
    local = scan.model.to_local(scan.points)
    octree = build_octree(local, cfg.octree)
    full, frame = octree.full, octree.frame
    normals, planarity = leaf_normals(full.counts, full.sum_xyz, full.sum_outer,
                                      full_face_neighbours(full.codes))
    orientation = classify_orientation(normals, planarity > 0, horizontal_tolerance_deg=20,
                                       vertical_tolerance_deg=20)
    storeys = storey_stage.detect_storeys(full.ijk, orientation, frame=frame,
                                          trajectory_local=scan.model.to_local(scan.trajectory),
                                          cfg=cfg.storeys)
    available = ~(storeys.is_floor | storeys.is_ceiling)
    walls = wall_stage.detect_walls(full.ijk, orientation, storeys.leaf_storey, storeys.storeys, available,
                                    leaf_size_m=frame.leaf_size_m, cfg=cfg.walls)
    result = detect_stairs(full.ijk, orientation, storeys.leaf_storey, storeys.storeys,
                           available & ~walls.is_wall, leaf_size_m=frame.leaf_size_m, origin_m=frame.origin,
                           cfg=cfg.stairs)
    leaf = octree.point_leaf
    predicted = np.where(leaf >= 0, result.is_stair[np.maximum(leaf, 0)], False)
    true = scan.truth_class == LeafClass.STAIR
    for flight in np.unique(scan.truth_flight[scan.truth_flight >= 0]):
        assert predicted[scan.truth_flight == flight].mean() >= 0.5
    tp = (predicted & true).sum()
    assert 2 * tp / (predicted.sum() + true.sum()) >= 0.85
    # both runs of every U-turn are found, ascending in opposite directions
    assert len(result.flights) == 2 * len(scan.model.flights)

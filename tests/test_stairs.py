"""Stair flights from hand-built staircases sampled into leaves (tiny scenes, real normals)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

from app.config import StairConfig
from app.enrich.normals import classify_orientation, leaf_normals
from app.enrich.stair_treads import components, filled_below, open_above, riser_count, surface_pairs
from app.enrich.stairs import detect_stairs
from app.errors import InvalidConfig
from app.frame import OctreeFrame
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

    def points(self, direction: str, noise_m: float = 0.0, seed: int = 0, heading_deg: float | None = None):
        """Points with the run along ``direction``, or turned to ``heading_deg`` (anticlockwise from +x)."""
        pts = np.concatenate([p for p, _ in self.parts])
        labels = np.concatenate([np.full(len(p), lab) for p, lab in self.parts])
        s, a, z = pts.T
        if heading_deg is not None:
            c, n = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
            xyz = np.column_stack([20.0 + c * s - n * a, 20.0 + n * s + c * a, z])
            xyz += np.random.default_rng(seed).normal(0.0, noise_m, xyz.shape) if noise_m else 0.0
            return xyz, labels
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
    return frame, full.ijk, orientation, votes.argmax(1), frame.origin[2] + full.sum_xyz[:, 2] / full.counts


def _run(scene: Scene, direction: str, floors_z: list[float], *, noise_m=0.0, cfg=None, heading_deg=None):
    xyz, labels = scene.points(direction, noise_m, heading_deg=heading_deg)
    frame, ijk, orientation, leaf_label, mean_z = _leaves(xyz, labels)
    storeys = tuple(FakeStorey(i, z, z + 2.7) for i, z in enumerate(floors_z))
    result = detect_stairs(ijk, orientation, np.zeros(len(ijk), np.int16), storeys, leaf_label != FLOOR,
                           frame=frame, cfg=cfg or StairConfig(),
                           mean_z_m=mean_z, floor=leaf_label == FLOOR)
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
    assert f.tread_m == pytest.approx(0.27, abs=0.02)
    assert f.n_risers == 9
    assert f.width_m == pytest.approx(1.1, abs=0.15)
    assert f.bottom_z_m == pytest.approx(0.0, abs=0.02) and f.top_z_m == pytest.approx(height, abs=0.02)
    assert (f.bottom_storey, f.top_storey) == (0, 1)
    assert f.pitch_deg == pytest.approx(math.degrees(math.atan(0.175 / 0.27)), abs=3.0)
    x0, y0, x1, y1 = f.footprint_m
    run_len = x1 - x0 if direction[1] == "x" else y1 - y0
    assert run_len == pytest.approx(8 * 0.27, abs=0.15)
    assert f.surface_z_m is not None and np.nanmax(f.surface_z_m) <= height
    assert _f1(result.is_stair, leaf_label) >= 0.9
    assert not result.is_stair[leaf_label == OTHER].any()  # the table
    assert not result.is_stair[leaf_label == FLOOR].any()  # the floors it joins


@pytest.mark.parametrize("heading_deg", [17.0, 40.0, 128.0, 300.0])
def test_straight_flight_at_any_heading(heading_deg):
    scene, height = _straight(n_risers=12)
    result, leaf_label = _run(scene, "+x", [0.0, height], noise_m=0.005, heading_deg=heading_deg)
    assert len(result.flights) == 1
    f = result.flights[0]
    assert f.n_risers == 12 and f.riser_m == pytest.approx(0.175, abs=0.01)
    assert f.tread_m == pytest.approx(0.27, abs=0.03)
    # the ascent the record names is the axis nearest the heading
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    assert f.direction == (("+x" if c > 0 else "-x") if abs(c) >= abs(s) else ("+y" if s > 0 else "-y"))
    assert _f1(result.is_stair, leaf_label) >= 0.9
    assert not result.is_stair[leaf_label == OTHER].any()


@pytest.mark.parametrize("riser, tread", [(0.15, 0.30), (0.20, 0.22), (0.13, 0.33)])
def test_dimensions_follow_the_geometry(riser, tread):
    scene, height = _straight(n_risers=10, riser=riser, tread=tread, clutter=False)
    result, _ = _run(scene, "+x", [0.0, height], noise_m=0.01)
    assert len(result.flights) == 1
    f = result.flights[0]
    assert f.riser_m == pytest.approx(riser, abs=0.01)
    assert f.tread_m == pytest.approx(tread, abs=0.03)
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
def test_u_turn_with_landing_is_one_staircase(open_risers):
    scene, height, mid = _u_turn(open_risers)
    result, leaf_label = _run(scene, "+y", [0.0, height], noise_m=0.005)
    assert len(result.flights) == 1
    f = result.flights[0]
    assert f.n_risers == 18 and f.riser_m == pytest.approx(0.17, abs=0.01)
    assert (f.bottom_storey, f.top_storey) == (0, 1)
    assert f.bottom_z_m == pytest.approx(0.0, abs=0.02) and f.top_z_m == pytest.approx(height, abs=0.02)
    # its surface follows both runs and the landing between them
    assert np.nanmin(f.surface_z_m) < 0.5 and np.nanmax(f.surface_z_m) > height - 0.5
    assert np.isclose(f.surface_z_m, mid, atol=0.03).sum() * LEAF**2 > 1.5  # the landing
    assert _f1(result.is_stair, leaf_label) >= 0.9


def test_landing_the_storey_stage_took_for_a_floor_is_claimed_back():
    scene, height, mid = _u_turn(landing_available=False)
    storeys = [FakeStorey(0, 0.0, 2.7), FakeStorey(1, mid, 2.0, landing=True), FakeStorey(2, height, 2.7)]
    xyz, labels = scene.points("-x", 0.005)
    frame, ijk, orientation, leaf_label, mean_z = _leaves(xyz, labels)
    result = detect_stairs(ijk, orientation, np.zeros(len(ijk), np.int16), tuple(storeys),
                           leaf_label != FLOOR, frame=frame, cfg=StairConfig(),
                           mean_z_m=mean_z, floor=leaf_label == FLOOR)
    assert len(result.flights) == 1
    assert (result.flights[0].bottom_storey, result.flights[0].top_storey) == (0, 2)
    z = frame.origin[2] + (ijk[:, 2] + 0.5) * LEAF
    landing_leaves = (leaf_label == FLOOR) & (np.abs(z - mid) < 0.05)
    assert result.is_stair[landing_leaves].mean() > 0.8
    assert not result.is_stair[(leaf_label == FLOOR) & (z < 0.1)].any()  # the real floors stay floor


def test_top_treads_the_storey_stage_took_for_ceiling_are_treads():
    """The last treads lie at the height of the ceiling under the upper floor: a storey stage may call them
    ceiling; given that mask, the stair stage still finds every riser and claims them back."""
    scene, height = _straight(clutter=False)
    xyz, labels = scene.points("+y", 0.005)
    frame, ijk, orientation, leaf_label, mean_z = _leaves(xyz, labels)
    ceiling = (leaf_label == STAIR) & (mean_z > height - 0.4) & (mean_z < height - 0.1)
    storeys = (FakeStorey(0, 0.0, 2.7), FakeStorey(1, height, 2.7))
    def run(ceiling_mask):
        return detect_stairs(ijk, orientation, np.zeros(len(ijk), np.int16), storeys,
                             (leaf_label != FLOOR) & ~ceiling, frame=frame,
                             cfg=StairConfig(), mean_z_m=mean_z, floor=leaf_label == FLOOR,
                             ceiling=ceiling_mask)

    assert run(None).flights[0].top_z_m < height - 0.3  # the flight seems to stop short of its floor
    result = run(ceiling)
    assert len(result.flights) == 1 and result.flights[0].n_risers == 9
    assert result.flights[0].top_z_m == pytest.approx(height, abs=0.02)
    assert result.is_stair[ceiling].mean() > 0.9


def test_sparse_scan_with_coarse_leaves():
    """About two points per 0.15 m leaf, a third of the treads' points gone: the flight is still found."""
    scene, height = _straight(n_risers=14, clutter=False)
    xyz, labels = scene.points("+x", 0.005, heading_deg=33.0)
    keep = np.random.default_rng(5).random(len(xyz)) < 0.02
    xyz, labels = xyz[keep], labels[keep]
    leaf = 0.15
    frame = frame_for(xyz.min(0) - 0.5, xyz.max(0) + 0.5, leaf_size_m=leaf, max_depth=21)
    full, point_leaf = build_full_leaves(xyz, frame, min_points_per_leaf=1)
    votes = np.zeros((len(full), 3), np.int64)
    np.add.at(votes, (point_leaf, labels), 1)
    leaf_label = votes.argmax(1)
    result = detect_stairs(full.ijk, np.zeros(len(full), np.int8), np.zeros(len(full), np.int16),
                           (FakeStorey(0, 0.0, 2.7), FakeStorey(1, height, 2.7)), leaf_label != FLOOR,
                           frame=frame, cfg=StairConfig(),
                           mean_z_m=frame.origin[2] + full.sum_xyz[:, 2] / full.counts,
                           floor=leaf_label == FLOOR)
    assert len(result.flights) == 1 and result.flights[0].n_risers == 14
    stair = leaf_label == STAIR
    assert result.is_stair[stair].mean() >= 0.8


@pytest.mark.parametrize("riser, tread", [(0.30, 0.19), (0.04, 0.40)])
def test_too_steep_or_too_flat_is_rejected(riser, tread):
    scene, height = _straight(n_risers=9, riser=riser, tread=tread, clutter=False)
    result, _ = _run(scene, "+x", [0.0, height])
    assert result.flights == ()
    assert not result.is_stair.any()


@pytest.mark.parametrize("slope_deg", [4.0, 25.0])
def test_smooth_slope_is_not_a_stair(slope_deg):
    """A ramp (or a sloped ceiling seen as a surface): no risers, not a stair."""
    scene = Scene()
    _floors(scene, -2.0, 0.0, -0.5, 1.7, 0.0)
    s, a = np.meshgrid(np.arange(0, 3, SPACING), np.arange(0, 1.2, SPACING), indexing="ij")
    top = math.tan(math.radians(slope_deg)) * 3.0
    scene.add(np.column_stack([s.ravel(), a.ravel(), math.tan(math.radians(slope_deg)) * s.ravel()]), OTHER)
    _floors(scene, 3.0, 5.0, -0.5, 1.7, top)
    result, _ = _run(scene, "+x", [0.0, top])
    assert result.flights == () and not result.is_stair.any()


def test_flight_seen_from_one_end_and_a_stack_of_boxes():
    """A flight whose upper floor the scan never saw still rises well over a metre from the floor it joins;
    boxes stacked in steps beside a floor do not."""
    scene = Scene()
    n, riser = 12, 0.175
    _floors(scene, -1.5, 0.0, -0.5, 1.6, 0.0)
    scene.flight(s0=0.0, a0=0.0, n_risers=n, riser=riser, tread=0.27, width=1.1)
    result, leaf_label = _run(scene, "+x", [0.0, 2.8], noise_m=0.005)
    assert len(result.flights) == 1 and result.flights[0].top_z_m > 1.5
    boxes = Scene()
    _floors(boxes, -1.0, 3.0, -1.0, 2.0, 0.0)
    for k in range(1, 4):
        boxes.add(_rect_h(0.3 * k, 0.3 * (k + 1), 0.0, 1.0, 0.17 * k), OTHER)
    result, _ = _run(boxes, "+x", [0.0, 2.8], noise_m=0.005)
    assert result.flights == () and not result.is_stair.any()


def test_flat_table_is_not_a_stair():
    scene = Scene()
    _floors(scene, 0, 4, 0, 4, 0.0)
    scene.add(_rect_h(1.0, 3.0, 1.0, 2.5, 0.75), OTHER)
    scene.add(_rect_h(1.0, 2.0, 3.0, 3.5, 0.45), OTHER)  # a bench
    scene.add(_rect_h(3.2, 3.6, 0.5, 0.9, 0.2), OTHER)  # a low box on the floor
    result, _ = _run(scene, "+x", [0.0, 3.0])
    assert result.flights == () and not result.is_stair.any()


def test_no_storeys_and_nothing_available():
    """Without storeys, floors larger than a landing are the levels a flight joins."""
    scene = Scene()
    n, riser = 9, 0.175
    run = (n - 1) * 0.27
    _floors(scene, -4.0, 0.0, -2.0, 3.0, 0.0)
    _floors(scene, run, run + 4.0, -2.0, 3.0, n * riser)
    scene.flight(s0=0.0, a0=0.0, n_risers=n, riser=riser, tread=0.27, width=1.1)
    xyz, labels = scene.points("+x")
    frame, ijk, orientation, _, mean_z = _leaves(xyz, labels)
    n = len(ijk)
    result = detect_stairs(ijk, orientation, np.zeros(n, np.int16), (), np.ones(n, bool), frame=frame,
                           cfg=StairConfig(), mean_z_m=mean_z)
    assert len(result.flights) == 1 and result.flights[0].bottom_storey == -1
    assert result.flights[0].n_risers == 9
    result = detect_stairs(ijk, orientation, np.zeros(n, np.int16), (), np.zeros(n, bool), frame=frame,
                           cfg=StairConfig())
    assert result.flights == () and result.responses == {}


def test_bad_input_raises():
    with pytest.raises(ValueError):
        detect_stairs(np.zeros((3, 3), np.int32), np.zeros(2, np.int8), np.zeros(3, np.int16), (),
                      np.ones(3, bool), frame=OctreeFrame(np.zeros(3), LEAF, 8), cfg=StairConfig())
    with pytest.raises(InvalidConfig):
        detect_stairs(np.zeros((3, 3), np.int32), np.zeros(3, np.int8), np.zeros(3, np.int16), (),
                      np.ones(3, bool), frame=OctreeFrame(np.zeros(3), LEAF, 8),
                      cfg=dataclasses.replace(StairConfig(), level_tolerance_m=0.1))


# --- building blocks against simple references -------------------------------------------------------------


def test_open_above_needs_the_whole_clearance():
    ijk = np.array([[0, 0, 0], [0, 0, 3], [1, 0, 0], [1, 0, 5], [2, 2, 2]])
    assert open_above(ijk, np.ones(5, bool), 3).tolist() == [False, True, True, True, True]
    assert open_above(ijk, np.ones(5, bool), 5).tolist() == [False, True, False, True, True]
    assert not open_above(ijk, np.zeros(5, bool), 1).any()


def test_sparse_wall_stands_below_its_leaves_and_is_no_stair():
    """A sparse wall with holes: the leaf under each hole has open space above it and a wall below it."""
    scene = Scene()
    _floors(scene, -3.0, 3.0, -3.0, 3.0, 0.0)
    rng = np.random.default_rng(7)
    wall = _rect_v_x(0.0, -2.0, 2.0, 0.0, 2.6)
    wall = wall[rng.random(len(wall)) < 0.25]  # about two points per leaf: one leaf in seven empty
    scene.add(wall, OTHER)
    xyz, labels = scene.points("+x")
    frame, ijk, orientation, leaf_label, mean_z = _leaves(xyz, labels)
    vertical = np.full(len(ijk), 2, np.int8)  # every leaf called vertical
    share = filled_below(ijk, leaf_label == OTHER, 10, 20)
    high = (leaf_label == OTHER) & (mean_z > 1.2)
    assert np.median(share[high]) >= 0.5  # the wall stands below its upper leaves
    result = detect_stairs(ijk, vertical, np.zeros(len(ijk), np.int16), (FakeStorey(0, 0.0, 2.7),),
                           leaf_label != FLOOR, frame=frame, cfg=StairConfig(),
                           mean_z_m=mean_z, floor=leaf_label == FLOOR)
    assert result.flights == () and not result.is_stair.any()


def test_surface_pairs_match_a_brute_force_reference():
    rng = np.random.default_rng(2)
    ijk = np.unique(rng.integers(0, 8, (120, 3)), axis=0)
    z = (ijk[:, 2] + rng.random(len(ijk))) * 0.1
    a, b, dz = surface_pairs(ijk, z, max_step_m=0.25, leaf_size_m=0.1)
    found = {tuple(sorted(p)) for p in zip(a.tolist(), b.tolist(), strict=True)}
    expected = set()
    for p in range(len(ijk)):
        for q in range(p + 1, len(ijk)):
            d = np.abs(ijk[p, :2] - ijk[q, :2])
            if d.max() <= 2 and d.any() and abs(z[p] - z[q]) <= 0.25:
                expected.add((p, q))
    assert found == expected
    np.testing.assert_allclose(dz, z[b] - z[a])


def test_components_and_riser_count():
    labels = components(6, np.array([0, 1, 3]), np.array([1, 2, 4]), np.array([1, 1, 1, 1, 0, 1], bool))
    assert labels.tolist() == [0, 0, 0, 1, -1, 2]
    rng = np.random.default_rng(4)
    for _ in range(20):
        riser, n = rng.uniform(0.14, 0.21), int(rng.integers(3, 23))
        treads = riser * np.repeat(np.arange(1, n), 5) + rng.normal(0, 0.005, 5 * (n - 1))
        assert riser_count(treads, n * riser, min_riser_m=0.11, max_riser_m=0.23, min_steps=3) == n

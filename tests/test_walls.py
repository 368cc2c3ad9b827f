"""Walls vs furniture on tiny hand-built voxel scenes (5 cm leaves, one storey 2.7 m clear)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.config import WallConfig
from app.constants import LeafClass
from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_OTHER, ORIENT_VERTICAL
from app.enrich.storeys import Storey
from app.enrich.wall_axes import _main_walls
from app.enrich.walls import detect_walls
from app.frame import OctreeFrame

LEAF_M = 0.05
FRAME = OctreeFrame(origin=np.zeros(3), leaf_size_m=LEAF_M, depth=10)
CEILING_K = 55  # floor leaves at k = 0, ceiling leaves at k = 55: clear height cells 1..54 = 2.7 m
FACES = ("-x", "+x", "-y", "+y", "-z", "+z")


def shell(lo_m, hi_m, skip=("-z", "+z")):
    """Surface cells of the box [lo_m, hi_m) and their orientation; ``skip`` faces are left out (occluded)."""
    lo = np.floor(np.asarray(lo_m) / LEAF_M + 1e-9).astype(int)
    hi = np.ceil(np.asarray(hi_m) / LEAF_M - 1e-9).astype(int) - 1
    grid = np.stack(np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)], indexing="ij"),
                    axis=-1).reshape(-1, 3)
    at_lo, at_hi = grid == lo, grid == hi
    on = at_lo | at_hi
    keep = on.any(axis=1)
    for f in skip:
        axis = "xyz".index(f[1])
        face = at_lo[:, axis] if f[0] == "-" else at_hi[:, axis]
        # a skipped face's cells survive only where another kept face covers them
        others = [g for g in FACES if g not in skip and g[1] != f[1]]
        covered = np.zeros(len(grid), bool)
        for g in others:
            ax = "xyz".index(g[1])
            covered |= at_lo[:, ax] if g[0] == "-" else at_hi[:, ax]
        keep &= ~face | covered
    grid, on = grid[keep], on[keep]
    orient = np.full(len(grid), ORIENT_OTHER, np.int8)
    single = on.sum(axis=1) == 1
    orient[single & ~on[:, 2]] = ORIENT_VERTICAL
    orient[single & on[:, 2]] = ORIENT_HORIZONTAL
    return grid, orient


def scene(parts, size_m=(8.0, 6.0), ceiling_k=CEILING_K):
    """Leaves of floor + ceiling + parts: (ijk, orientation, leaf_storey, available, part index (-1 slab))."""
    nx, ny = round(size_m[0] / LEAF_M), round(size_m[1] / LEAF_M)
    # the floor is seen only where nothing stands on it, the ceiling where no wall reaches it
    hidden = np.zeros((2, nx, ny), bool)
    for cells, _ in parts:
        inside = (cells[:, 0] < nx) & (cells[:, 1] < ny)
        hidden[0, cells[inside, 0], cells[inside, 1]] = True
        top = inside & (cells[:, 2] == ceiling_k - 1)
        hidden[1, cells[top, 0], cells[top, 1]] = True
    slabs = [np.stack([*np.nonzero(~hidden[h]), np.full((~hidden[h]).sum(), k)], axis=1)
             for h, k in ((0, 0), (1, ceiling_k))]
    cells = [np.concatenate(slabs)] + [p[0] for p in parts]
    orient = [np.full(len(cells[0]), ORIENT_HORIZONTAL, np.int8)] + [p[1] for p in parts]
    label = np.concatenate([np.full(len(c), i - 1) for i, c in enumerate(cells)])
    ijk, first = np.unique(np.concatenate(cells), axis=0, return_index=True)
    label = label[first]
    return (ijk.astype(np.int32), np.concatenate(orient)[first], np.zeros(len(ijk), np.int16),
            label >= 0, label)


def room_walls(size_m=(8.0, 6.0), t=0.2, z1=2.75):
    """Four enclosing walls, inner faces only visible (a scan from inside)."""
    x, y = size_m
    return [shell((0, 0, 0.05), (t, y, z1), skip=("-x", "-z", "+z")),
            shell((x - t, 0, 0.05), (x, y, z1), skip=("+x", "-z", "+z")),
            shell((0, 0, 0.05), (x, t, z1), skip=("-y", "-z", "+z")),
            shell((0, y - t, 0.05), (x, y, z1), skip=("+y", "-z", "+z"))]


STOREY = (Storey(number=0, floor_z_m=0.05, ceiling_z_m=2.75, landing=False, area_m2=48.0),)


def run(parts, storeys=STOREY, **kw):
    ijk, orient, leaf_storey, available, label = scene(parts, **kw)
    result = detect_walls(ijk, orient, leaf_storey, storeys, available, frame=FRAME, cfg=WallConfig())
    return result, ijk, orient, label


def share_wall(result, label, part, orient=None, wanted=ORIENT_VERTICAL):
    sel = (label == part) if orient is None else (label == part) & (orient == wanted)
    return result.is_wall[sel].mean()


def test_single_wall_two_faces_full_height_is_wall():
    result, ijk, orient, label = run([shell((3.0, 1.0, 0.05), (3.2, 5.0, 2.75))])
    assert share_wall(result, label, 0, orient) == 1.0
    cand = result.candidates[0]
    wall = cand[(cand["axis"] == 0) & cand["verified"]]
    assert len(wall) == 1 and abs(wall["position_m"][0] - 3.1) < 0.1 and 0.15 < wall["thickness_m"][0] < 0.4
    assert not result.is_wall[label == -1].any()  # floor and ceiling are not the wall stage's
    assert len(result.lines[0]) >= 2


def test_cupboard_against_wall_is_furniture_wall_behind_is_wall():
    cupboard = shell((0.2, 2.0, 0.05), (0.8, 3.2, 1.85), skip=("-x", "-z"))
    parts = room_walls()
    occluded = (parts[0][0][:, 1] >= 40) & (parts[0][0][:, 1] < 64) & (parts[0][0][:, 2] <= 36)
    parts[0] = (parts[0][0][~occluded], parts[0][1][~occluded])
    result, ijk, orient, label = run(parts + [cupboard])
    assert not result.is_wall[label == 4].any()
    assert share_wall(result, label, 0, orient) > 0.98  # including the strip above the cupboard
    above = (label == 0) & (ijk[:, 1] >= 40) & (ijk[:, 1] < 64)
    assert above.sum() > 0 and result.is_wall[above].all()


@pytest.mark.parametrize("locker_x0", [2.0, 0.25], ids=["free_standing", "two_cells_from_the_wall"])
def test_tall_locker_under_dropped_ceiling_is_not_wall(locker_x0):
    # a 2.05 m locker under a 2.2 m ceiling covers 93 % of the height: only the gap to the ceiling tells. Two
    # cells from the wall's face the wall touches the ceiling, the locker does not, and it may not borrow
    # the wall's contact
    ceiling_k = 44
    z1 = ceiling_k * LEAF_M
    parts = [shell((0, 0, 0.05), (0.2, 6.0, z1), skip=("-x", "-z", "+z")),
             shell((7.8, 0, 0.05), (8.0, 6.0, z1), skip=("+x", "-z", "+z")),
             shell((locker_x0, 2.0, 0.05), (locker_x0 + 0.6, 3.2, 2.05), skip=("-z",))]
    storeys = (Storey(number=0, floor_z_m=0.05, ceiling_z_m=z1, landing=False, area_m2=48.0),)
    result, ijk, orient, label = run(parts, storeys=storeys, ceiling_k=ceiling_k)
    assert not result.is_wall[label == 2].any()
    assert share_wall(result, label, 0, orient) == 1.0


def test_stair_in_line_with_wall_is_not_wall():
    wall = shell((0.0, 3.0, 0.05), (4.0, 3.2, 2.75))
    # closed steps with a 0.3 m waist, their side flush with the wall's face
    steps = [shell((4.0 + 0.27 * i, 1.9, max(0.05, 0.175 * (i + 1) - 0.3)),
                   (4.27 + 0.27 * i, 3.0, 0.175 * (i + 1)), skip=()) for i in range(13)]
    result, ijk, orient, label = run([wall, *steps], size_m=(8.0, 6.0))
    assert share_wall(result, label, 0, orient) > 0.95
    # only where the first step touches the wall's end (one column of smoothing) may a leaf be taken
    stair_wall = result.is_wall & (label >= 1)
    assert not (stair_wall & (ijk[:, 0] > 80)).any() and stair_wall.sum() <= 0.001 * (label >= 1).sum()


def test_pillar_is_wall():
    pillar = shell((4.0, 3.0, 0.05), (4.3, 3.3, 2.75))
    result, ijk, orient, label = run(room_walls() + [pillar])
    assert share_wall(result, label, 4, orient) == 1.0


def test_table_is_not_wall():
    legs = [shell((x, y, 0.05), (x + 0.05, y + 0.05, 0.71)) for x in (3.0, 4.5) for y in (2.0, 2.75)]
    top = shell((3.0, 2.0, 0.71), (4.55, 2.8, 0.76), skip=())
    result, ijk, orient, label = run(room_walls() + legs + [top])
    assert not result.is_wall[label >= 4].any()
    assert share_wall(result, label, 1, orient) == 1.0


def test_door_opening_lintel_is_wall_opening_is_not():
    # wall along y at x = 4.0 .. 4.2 with a 0.9 m door (y 2.5 .. 3.4, 2.1 m high) and a doorstop in it
    below = shell((4.0, 0.2, 0.05), (4.2, 2.5, 2.75)), shell((4.0, 3.4, 0.05), (4.2, 5.8, 2.75))
    lintel = shell((4.0, 2.5, 2.15), (4.2, 3.4, 2.75), skip=("+z", "-y", "+y"))
    doorstop = shell((4.05, 2.9, 0.05), (4.15, 3.0, 0.35), skip=("-z",))
    result, ijk, orient, label = run(room_walls() + [*below, lintel, doorstop])
    assert share_wall(result, label, 4, orient) == 1.0 and share_wall(result, label, 5, orient) == 1.0
    assert share_wall(result, label, 6, orient) > 0.9
    opening = ((ijk[:, 1] >= 50) & (ijk[:, 1] < 68) & (ijk[:, 2] * LEAF_M < 2.1)
               & (ijk[:, 0] >= 80) & (ijk[:, 0] < 84))
    assert opening.sum() > 0 and not result.is_wall[opening].any()


def test_landings_and_empty_input_give_no_walls():
    # a landing has no walls of its own; a wall through it is still found on its vertical runs
    landing = (Storey(number=0, floor_z_m=0.05, ceiling_z_m=2.75, landing=True, area_m2=3.0),)
    result, ijk, orient, label = run([shell((3.0, 1.0, 0.05), (3.2, 5.0, 2.75))], storeys=landing)
    assert len(result.lines[0]) == 0 and len(result.segments[0]) == 0 and len(result.candidates[0]) == 0
    assert share_wall(result, label, 0, orient) == 1.0
    empty = detect_walls(np.zeros((0, 3), np.int32), np.zeros(0, np.int8), np.zeros(0, np.int16), STOREY,
                         np.zeros(0, bool), frame=FRAME, cfg=WallConfig())
    assert empty.is_wall.shape == (0,)


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="detect_walls"):
        detect_walls(np.zeros((3, 3), np.int32), np.zeros(2, np.int8), np.zeros(3, np.int16), STOREY,
                     np.ones(3, bool), frame=FRAME, cfg=WallConfig())


def test_main_walls_outermost_repeated_and_furniture_rules():
    own = np.array([[0, 4], [10, 11], [40, 44], [60, 61], [100, 104]])
    other_storey = [np.array([[0, 4], [39, 43], [100, 104]])]
    main, furniture = _main_walls(own, other_storey, tolerance_cells=2, offset_cells=14)
    assert main.tolist() == [True, False, True, False, True]
    # 10..11 is 6 cells from the outer wall: a cupboard front; 60..61 is 16 cells from any main wall
    assert furniture.tolist() == [False, True, False, False, False]


@settings(max_examples=examples(5), deadline=None)
@given(st.integers(0, 500), st.integers(0, 500), st.integers(0, 40), st.integers(0, 2**31 - 1))
def test_walls_invariant_under_translation_and_leaf_order(di, dj, dk, seed):
    pillar = shell((4.0, 3.0, 0.05), (4.3, 3.3, 2.75))
    ijk, orient, leaf_storey, available, label = scene(room_walls() + [pillar])
    base = detect_walls(ijk, orient, leaf_storey, STOREY, available, frame=FRAME, cfg=WallConfig())
    order = np.random.default_rng(seed).permutation(len(ijk))
    moved = ijk[order] + np.array([di, dj, dk], np.int32)
    shifted = (Storey(number=0, floor_z_m=0.05 + dk * LEAF_M, ceiling_z_m=2.75 + dk * LEAF_M, landing=False,
                      area_m2=48.0),)
    again = detect_walls(moved, orient[order], leaf_storey[order], shifted, available[order],
                         frame=FRAME, cfg=WallConfig())
    assert np.array_equal(again.is_wall, base.is_wall[order])
    assert base.is_wall.sum() > 0


def test_wall_with_oblique_normals_is_found_by_its_column_cover():
    # the same full-height slab, but no leaf has a vertical normal: no Hough line verifies it along the
    # axes, its columns' cover still makes it wall
    cells, orient = shell((3.0, 1.0, 0.05), (3.2, 5.0, 2.75))
    result, ijk, orient_out, label = run([(cells, np.full(len(orient), ORIENT_OTHER, np.int8))])
    assert len(result.candidates[0]) > 0 and not result.candidates[0]["verified"].any()
    assert result.is_wall[label == 0].mean() > 0.99


def slanted_wall(start, end, t=0.2, z=(0.05, 2.75), gap=None):
    """Leaves of a wall of thickness ``t`` from ``start`` to ``end`` (m, plan) at any angle; ``gap`` (u0, u1,
    head_m) leaves a doorway from u0 to u1 m along it, open below head_m."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = np.linalg.norm(end - start)
    u = (end - start) / length
    v = np.array([-u[1], u[0]])
    su, sv, sz = np.meshgrid(np.arange(0, length, LEAF_M / 3), np.arange(-t / 2, t / 2 + 1e-9, LEAF_M / 3),
                             np.arange(z[0], z[1], LEAF_M / 2), indexing="ij")
    keep = np.ones(su.shape, bool)
    if gap is not None:
        keep &= ~((su >= gap[0]) & (su < gap[1]) & (sz < gap[2]))
    xy = start + su[keep, None] * u + sv[keep, None] * v
    cells = np.unique(np.floor(np.column_stack([xy, sz[keep]]) / LEAF_M).astype(int), axis=0)
    return cells, np.full(len(cells), ORIENT_VERTICAL, np.int8)


# an axis-aligned and a slanted wall in the edit loop, three more angles in the whole suite
@pytest.mark.parametrize(
    "angle_deg", [0.0, 30.0, *(pytest.param(angle, marks=pytest.mark.slow) for angle in (17.0, 45.0, 62.0))]
)
def test_wall_at_any_angle_is_wall_and_its_door_stays_open(angle_deg):
    a = np.radians(angle_deg)
    start = np.array([1.5, 1.0])
    end = start + 5.0 * np.array([np.cos(a), np.sin(a)]) * (0.8 if angle_deg > 40 else 1.0)
    wall = slanted_wall(start, end, gap=(1.5, 2.4, 2.1))
    cabinet = shell((5.0, 4.6, 0.05), (5.8, 5.4, 1.0), skip=("-z",))
    result, ijk, orient, label = run([wall, cabinet])
    assert share_wall(result, label, 0) > 0.97
    assert not result.is_wall[label == 1].any()
    # under the lintel of the doorway nothing is occupied, so nothing was filled; the lintel is wall
    lintel = (label == 0) & (ijk[:, 2] * LEAF_M > 2.15)
    assert lintel.sum() > 0 and result.is_wall[lintel].mean() > 0.95


def test_curved_wall_is_wall_and_a_chain_of_segments():
    phi = np.linspace(0, np.pi / 2, 12)
    centre, radius = np.array([1.0, 1.0]), 4.0
    arc = centre + radius * np.column_stack([np.cos(phi), np.sin(phi)])
    pieces = [slanted_wall(p0, p1) for p0, p1 in zip(arc[:-1], arc[1:], strict=True)]
    cells = np.unique(np.concatenate([c for c, _ in pieces]), axis=0)
    result, ijk, orient, label = run([(cells, np.full(len(cells), ORIENT_VERTICAL, np.int8))])
    assert share_wall(result, label, 0) > 0.97
    segments = result.segments[0]
    assert len(segments) >= 5  # 6.3 m of arc in 1 m pieces
    ends = (segments * LEAF_M - centre).reshape(-1, 2)
    assert np.all(np.abs(np.linalg.norm(ends, axis=1) - radius) < 0.35)


def test_shelving_short_of_the_ceiling_in_a_room_is_not_wall():
    shelving = shell((3.0, 2.0, 0.05), (3.45, 4.0, 2.4), skip=("-z",))
    result, ijk, orient, label = run(room_walls() + [shelving])
    assert not result.is_wall[label == 4].any()
    assert all(share_wall(result, label, w, orient) == 1.0 for w in range(4))


@pytest.mark.slow
def test_synthetic_building_wall_and_obstacle_scores():
    # ground truth is read here only, to score the labels of the whole enrichment chain
    from app.config import PipelineConfig
    from app.octree.build import build_octree
    from app.pipeline import enrich, per_point_labels
    from app.synth import SUITE, generate
    from app.timing import BuildContext

    scan = generate(SUITE["single_storey"])
    xyz = scan.model.to_local(scan.points)
    config = PipelineConfig()
    shift = xyz.min(axis=0)  # the local frame starts at the cloud minimum
    octree = build_octree(xyz - shift, config.octree)
    enrichment = enrich(octree, scan.model.to_local(scan.trajectory) - shift, config, BuildContext())
    predicted, _ = per_point_labels(octree.point_leaf, enrichment)

    def f1(code):
        tp = np.sum((predicted == code) & (scan.truth_class == code))
        return 2 * tp / (np.sum(predicted == code) + np.sum(scan.truth_class == code))

    assert f1(LeafClass.WALL) >= 0.95
    assert f1(LeafClass.OBSTACLE) >= 0.85


def with_floor(arrays, cells):
    """``scene`` arrays plus floor leaves (claimed, horizontal) at the (i, j) ``cells``, k = 0."""
    ijk, orient, leaf_storey, available, label = arrays
    extra = np.column_stack([cells, np.zeros(len(cells), int)]).astype(np.int32)
    flat = np.full(len(extra), ORIENT_HORIZONTAL, np.int8)
    return (np.concatenate([ijk, extra]), np.concatenate([orient, flat]),
            np.zeros(len(ijk) + len(extra), np.int16),
            np.concatenate([available, np.zeros(len(extra), bool)]),
            np.concatenate([label, np.full(len(extra), -1)]))


def test_door_with_floor_through_it_lintel_underside_and_jambs_are_wall():
    # the lintel underside and the jamb edges fit horizontal or oblique planes; floor runs through the door
    below = shell((4.0, 0.2, 0.05), (4.2, 2.5, 2.75)), shell((4.0, 3.4, 0.05), (4.2, 5.8, 2.75))
    lintel = shell((4.0, 2.5, 2.15), (4.2, 3.4, 2.75), skip=("+z", "-y", "+y"))
    i, j = np.meshgrid(np.arange(80, 84), np.arange(50, 68), indexing="ij")
    ijk, orient, leaf_storey, available, label = with_floor(scene(room_walls() + [*below, lintel]),
                                                            np.column_stack([i.ravel(), j.ravel()]))
    result = detect_walls(ijk, orient, leaf_storey, STOREY, available, frame=FRAME, cfg=WallConfig())
    underside = (label == 6) & (orient == ORIENT_HORIZONTAL)
    assert underside.sum() > 10 and result.is_wall[underside].all()
    assert result.is_wall[(label == 4) | (label == 5)].all()  # jamb edges (oblique normals) included
    assert not result.is_wall[label == -1].any()


def test_wall_leaves_with_horizontal_normals_are_wall():
    # leaves on a wall's vertical edges and where it meets floor and ceiling fit planes of any direction
    cells, orient = shell((3.0, 1.0, 0.05), (3.2, 5.0, 2.75))
    tilted = np.random.default_rng(0).random(len(cells)) < 0.1
    orient = np.where(tilted, ORIENT_HORIZONTAL, orient).astype(np.int8)
    result, ijk, orient_out, label = run([(cells, orient)])
    assert tilted.sum() > 50 and result.is_wall[(label == 0) & (orient_out == ORIENT_HORIZONTAL)].all()


def test_locker_does_not_borrow_the_dropped_ceiling_behind_the_wall():
    # room x < 4 has a 2.15 m dropped ceiling, room x > 4.2 a 2.75 m one with a 2.05 m locker against the
    # partition; the ceiling above the locker is scanned in every other column only
    partition = shell((4.0, 0.0, 0.05), (4.2, 6.0, 2.75))
    locker = shell((4.2, 2.0, 0.05), (4.8, 3.2, 2.05), skip=("-z", "-x"))
    # the locker hides the partition's face behind it
    hidden = (partition[0][:, 0] == 83) & (partition[0][:, 1] >= 40) & (partition[0][:, 1] < 64) & (
        partition[0][:, 2] <= 40)
    partition = (partition[0][~hidden], partition[1][~hidden])
    ijk, orient, leaf_storey, available, label = scene(room_walls() + [partition, locker])
    ceiling = label == -1
    ceiling &= ijk[:, 2] == CEILING_K
    drop = ceiling & ((ijk[:, 0] < 80) | ((ijk[:, 0] >= 84) & (ijk[:, 0] < 96) & (ijk[:, 1] >= 40)
                                          & (ijk[:, 1] < 64) & ((ijk[:, 0] + ijk[:, 1]) % 2 == 0)))
    dropped = ijk[drop & (ijk[:, 0] < 80)].copy()
    dropped[:, 2] = 43
    keep = ~drop & ~((label >= 0) & (ijk[:, 0] < 80) & (ijk[:, 2] >= 43))
    ijk = np.concatenate([ijk[keep], dropped])
    orient = np.concatenate([orient[keep], np.full(len(dropped), ORIENT_HORIZONTAL, np.int8)])
    available = np.concatenate([available[keep], np.zeros(len(dropped), bool)])
    label = np.concatenate([label[keep], np.full(len(dropped), -1)])
    result = detect_walls(ijk, orient, np.zeros(len(ijk), np.int16), STOREY, available, frame=FRAME,
                          cfg=WallConfig())
    assert (label == 5).sum() > 0 and not result.is_wall[label == 5].any()
    assert result.is_wall[(label == 4) & (ijk[:, 0] >= 82) & (orient == ORIENT_VERTICAL)].mean() > 0.95


def test_wall_top_hidden_over_a_short_stretch_is_wall():
    # behind the top of a stair flight the wall's last 0.4 m under the ceiling is hidden over 0.4 m of its
    # length: the stretch is tall but misses the ceiling, between full-height wall on both sides
    cells, orient = shell((0.0, 0.0, 0.05), (8.0, 0.2, 2.75), skip=("-y", "-z", "+z"))
    hidden = (cells[:, 0] >= 60) & (cells[:, 0] < 68) & (cells[:, 2] * LEAF_M >= 2.35)
    walls = room_walls()
    walls[2] = (cells[~hidden], orient[~hidden])
    result, ijk, orient_out, label = run(walls)
    stretch = (label == 2) & (ijk[:, 0] >= 60) & (ijk[:, 0] < 68)
    assert stretch.sum() > 100 and result.is_wall[stretch].all()


def test_short_gap_of_sparse_face_columns_is_wall():
    # three columns of the face hold only a few low leaves (a sparse scan, balusters in front): still wall
    cells, orient = shell((0.0, 0.0, 0.05), (8.0, 0.2, 2.75), skip=("-y", "-z", "+z"))
    sparse = (cells[:, 0] >= 70) & (cells[:, 0] < 73) & ((cells[:, 2] % 6 != 0) | (cells[:, 2] > 20))
    walls = room_walls()
    walls[2] = (cells[~sparse], orient[~sparse])
    result, ijk, orient_out, label = run(walls)
    columns = (label == 2) & (ijk[:, 0] >= 70) & (ijk[:, 0] < 73)
    assert columns.sum() >= 9 and result.is_wall[columns].all()


def test_noise_between_the_faces_of_a_thick_wall_is_wall():
    # a 0.4 m wall; noise off a face leaves a few leaves inside it at mid height
    wall = shell((3.0, 1.0, 0.05), (3.4, 5.0, 2.75))
    inside = np.array([[63, j, k] for j in range(30, 70, 7) for k in (20, 30)], np.int32)
    result, ijk, orient, label = run([wall, (inside, np.full(len(inside), ORIENT_OTHER, np.int8))])
    assert (label == 1).sum() == len(inside) and result.is_wall[label == 1].all()
    assert share_wall(result, label, 0, orient) == 1.0


def test_handrail_flush_on_a_wall_is_not_wall():
    # a 5 cm handrail fixed flush on the wall's face at 0.9 m: it lies in the face's column and one leaf
    # into the room, and it hides the face behind it
    rail_k, rail_i = 18, (3, 4)
    walls = room_walls()
    cells, orient = walls[0]
    behind = (cells[:, 2] == rail_k) & (cells[:, 1] >= 20) & (cells[:, 1] < 100) & (cells[:, 0] == rail_i[0])
    walls[0] = (cells[~behind], orient[~behind])
    rail = np.array([[i, j, rail_k] for i in rail_i for j in range(20, 100)], np.int32)
    result, ijk, orient_out, label = run(walls + [(rail, np.full(len(rail), ORIENT_VERTICAL, np.int8))])
    assert (label == 4).sum() == len(rail) and not result.is_wall[label == 4].any()
    assert share_wall(result, label, 0, orient_out) == 1.0


def test_walls_without_their_storey_are_found_on_vertical_runs():
    # the storey stage found no storey here: the walls still run from the floor to the ceiling, the cabinet
    # and the locker against them stop short of it
    cabinet = shell((0.2, 1.0, 0.05), (0.65, 2.2, 1.15), skip=("-x", "-z"))
    locker = shell((7.3, 2.0, 0.05), (7.8, 3.2, 1.95), skip=("+x", "-z"))
    walls = room_walls()
    for index, part in ((0, cabinet), (1, locker)):
        cells, orient = walls[index]
        box_j = (part[0][:, 1].min(), part[0][:, 1].max())
        box_k = part[0][:, 2].max()
        hidden = (cells[:, 1] >= box_j[0]) & (cells[:, 1] <= box_j[1]) & (cells[:, 2] <= box_k) & (
            np.abs(cells[:, 0] - part[0][:, 0].min()) <= 1 if index == 0 else
            np.abs(cells[:, 0] - part[0][:, 0].max()) <= 1)
        walls[index] = (cells[~hidden], orient[~hidden])
    result, ijk, orient, label = run(walls + [cabinet, locker], storeys=())
    assert share_wall(result, label, 2, orient) == 1.0 and share_wall(result, label, 3, orient) == 1.0
    # without a storey the wall over a piece of furniture misses its floor end: only the free stretches
    free = (label <= 1) & (label >= 0) & ((ijk[:, 1] < 18) | (ijk[:, 1] > 66))
    assert free.sum() > 1000 and result.is_wall[free].mean() > 0.99
    assert not result.is_wall[label >= 4].any()
    assert not result.is_wall[label == -1].any()

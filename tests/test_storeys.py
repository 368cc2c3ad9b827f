"""Storeys, floors and ceilings from hand-built full leaves (10 cm leaves, every cell of a surface full)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.config import StoreyConfig
from app.enrich.columns import VerticalIndex, level_band
from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_VERTICAL
from app.enrich.storeys import detect_storeys
from app.errors import InvalidPointCloud, InvalidTrajectory
from app.octree.types import OctreeFrame

LEAF_M = 0.1
FRAME = OctreeFrame(origin=np.array([0.0, 0.0, 0.0]), leaf_size_m=LEAF_M, depth=8)
SIZE = (80, 60)  # 8 m x 6 m


class Building:
    """Leaves of a box building: slabs (floor top + underside), perimeter walls, and extra plates."""

    def __init__(self) -> None:
        self.cells: list[np.ndarray] = []
        self.orientation: list[np.ndarray] = []
        self.kinds: list[str] = []

    def plate(self, k: int, i0: int = 0, j0: int = 0, i1: int = SIZE[0], j1: int = SIZE[1],
              kind: str = "floor"):
        i, j = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
        self._add(np.column_stack([i.ravel(), j.ravel(), np.full(i.size, k)]), ORIENT_HORIZONTAL, kind)
        return self

    def walls(self, k0: int, k1: int):
        i, j = np.meshgrid(np.arange(SIZE[0]), np.arange(SIZE[1]), indexing="ij")
        edge = (i == 0) | (j == 0) | (i == SIZE[0] - 1) | (j == SIZE[1] - 1)
        for k in range(k0, k1 + 1):
            self._add(np.column_stack([i[edge], j[edge], np.full(edge.sum(), k)]), ORIENT_VERTICAL, "wall")
        return self

    def storeys(self, floor_rows: list[int], slab_rows: int = 3):
        """Floors at ``floor_rows``; each floor above the first has a slab underside ``slab_rows`` below."""
        for n, k in enumerate(floor_rows):
            self.plate(k)
            if n:
                self.plate(k - slab_rows, kind="ceiling")
            top = floor_rows[n + 1] - slab_rows - 1 if n + 1 < len(floor_rows) else k + 26
            self.walls(k + 1, top)
        self.plate(floor_rows[-1] + 27, kind="ceiling")  # the roof underside
        return self

    def _add(self, cells, orientation, kind):
        self.cells.append(cells.astype(np.int32))
        self.orientation.append(np.full(len(cells), orientation, np.int8))
        self.kinds.append(kind)

    def arrays(self):
        ijk = np.concatenate(self.cells)
        # one leaf per cell: later parts (tables, landings) do not double cells of earlier ones
        _, first = np.unique(ijk, axis=0, return_index=True)
        keep = np.sort(first)
        kind = np.concatenate([[kind] * len(c) for kind, c in zip(self.kinds, self.cells, strict=True)])
        return ijk[keep], np.concatenate(self.orientation)[keep], kind[keep]


def walk(floor_rows: list[int], height_m: float = 1.5) -> np.ndarray:
    """A trajectory zig-zagging through the room at ``height_m`` above each floor (0.1 m samples)."""
    x = np.linspace(1.0, 7.0, 60)
    y = 3.0 + 1.5 * np.sin(x)
    return np.concatenate([np.column_stack([x, y, np.full_like(x, (k + 1) * LEAF_M + height_m)])
                           for k in floor_rows])


def detect(building: Building, trajectory=None, **changes):
    ijk, orientation, kind = building.arrays()
    result = detect_storeys(ijk, orientation, frame=FRAME, trajectory_local=trajectory,
                            cfg=dataclasses.replace(StoreyConfig(), **changes))
    return result, ijk, kind


@pytest.mark.parametrize("with_trajectory", [False, True])
def test_two_slabs_make_two_storeys(with_trajectory):
    result, ijk, kind = detect(Building().storeys([0, 30]), walk([0, 30]) if with_trajectory else None)
    assert [s.number for s in result.storeys] == [0, 1]
    assert not any(s.landing for s in result.storeys)
    # walking surface at the top of the floor leaves: cell row k spans k*0.1 .. (k+1)*0.1
    assert [s.floor_z_m for s in result.storeys] == pytest.approx([0.05, 3.05], abs=LEAF_M / 2)
    assert [s.ceiling_z_m for s in result.storeys] == pytest.approx([2.75, 5.75], abs=LEAF_M / 2)
    # measured on 2 x 2-leaf columns: the ring of columns holding a wall leaf has no headroom
    assert result.storeys[0].area_m2 == pytest.approx(7.6 * 5.6, rel=0.05)
    # floor cells under a wall's column are wall feet: the wall blocks the space above them
    inner = (ijk[:, 0] > 0) & (ijk[:, 1] > 0) & (ijk[:, 0] < SIZE[0] - 1) & (ijk[:, 1] < SIZE[1] - 1)
    assert np.array_equal(result.is_floor[inner], (kind == "floor")[inner])
    assert np.array_equal(result.is_ceiling[inner], (kind == "ceiling")[inner])
    assert not (result.is_floor | result.is_ceiling)[kind == "wall"].any()


def test_a_slab_whose_faces_share_one_band_gives_its_top_as_the_floor():
    # at a coarse leaf both faces of a thin slab fall in one band of rows; the underside, seen densely from
    # the storey below, must not pull the floor a row down: a third of the top's cells hold no leaf
    building = Building().storeys([0, 30], slab_rows=1)
    ijk, orientation, kind = building.arrays()
    rng = np.random.default_rng(3)
    sparse_top = (ijk[:, 2] == 30) & (kind == "floor") & (rng.random(len(ijk)) < 0.35)
    keep = ~sparse_top
    result = detect_storeys(ijk[keep], orientation[keep], frame=FRAME, trajectory_local=None,
                            cfg=StoreyConfig())
    assert [s.number for s in result.storeys] == [0, 1]
    assert result.storeys[1].floor_z_m == pytest.approx(3.05, abs=0.02)


def test_leaves_belong_to_the_storey_whose_floor_slab_they_are_in():
    result, ijk, kind = detect(Building().storeys([0, 30]))
    k = ijk[:, 2]
    assert np.all(result.leaf_storey[k < 27] == 0)
    # the slab underside at row 27 is storey 0's ceiling; the rest of the slab is storey 1's floor slab
    assert result.is_ceiling[k == 27].any()
    assert np.all(result.leaf_storey[result.is_ceiling & (k == 27)] == 0)
    assert np.all(result.leaf_storey[(k >= 27) & ~result.is_ceiling] == 1)
    assert np.all(result.leaf_storey[result.is_ceiling & (k == 57)] == 1)  # the roof underside
    assert result.leaf_storey.dtype == np.int16


def test_histogram_peaks_include_the_edge_rows():
    result, _, _ = detect(Building().storeys([0, 30]))
    histogram = result.histogram
    assert histogram.counts[0] >= histogram.threshold
    assert 0 in histogram.peak_bins.tolist()
    assert len(histogram.bin_z_m) == len(histogram.counts)


@pytest.mark.parametrize("table_cells", [(10, 10), (30, 20)])
def test_table_tops_are_not_floors(table_cells):
    # 1 m2 and 6 m2 of table tops at 0.75 m, forced to be histogram peaks by a zero percentile
    di, dj = table_cells
    building = Building().storeys([0, 30]).plate(7, 20, 20, 20 + di, 20 + dj, kind="table")
    result, _, kind = detect(building, peak_percentile=0.0)
    assert [s.floor_z_m for s in result.storeys] == pytest.approx([0.05, 3.05], abs=LEAF_M / 2)
    assert not result.is_floor[kind == "table"].any()
    assert not result.is_ceiling[kind == "table"].any()


def test_dropped_ceiling_is_a_ceiling_not_a_storey():
    # half the storey-0 room gets a ceiling 0.5 m below the slab underside (row 27)
    building = Building().storeys([0, 30]).plate(22, 0, 0, 40, 60, kind="dropped")
    result, _, kind = detect(building, peak_percentile=0.0)
    assert [s.floor_z_m for s in result.storeys] == pytest.approx([0.05, 3.05], abs=LEAF_M / 2)
    assert result.storeys[0].ceiling_z_m == pytest.approx(2.25, abs=LEAF_M / 2)
    assert result.is_ceiling[kind == "dropped"].all()


def test_dropped_ceiling_below_the_all_leaf_threshold_of_a_tall_building_is_found():
    # four storeys: floors and slab undersides fill more than the top 5 % of the z bins, so the half-room
    # dropped ceiling of storey 0 stays under the percentile; it stands out among the non-wall leaves
    building = Building().storeys([0, 30, 60, 90]).plate(22, 0, 0, 40, 60, kind="dropped")
    result, ijk, kind = detect(building)
    assert result.histogram.counts[22] < result.histogram.threshold
    assert [s.number for s in result.storeys] == [0, 1, 2, 3]
    assert result.is_ceiling[kind == "dropped"].all()
    assert result.storeys[0].ceiling_z_m == pytest.approx(2.25, abs=LEAF_M)


def test_furniture_background_makes_no_dropped_ceiling():
    # scattered leaves in every row of a furnished storey (some 3 m² a row) are no level of their own
    rng = np.random.default_rng(1)
    building = Building().storeys([0, 30])
    for k in range(3, 26):
        cells = rng.choice(SIZE[0] * SIZE[1], 300, replace=False)
        building._add(np.column_stack([cells // SIZE[1], cells % SIZE[1], np.full(300, k)]),
                      ORIENT_HORIZONTAL, "clutter")
    result, ijk, kind = detect(building)
    assert not result.is_ceiling[kind == "clutter"].any()
    assert result.storeys[0].ceiling_z_m == pytest.approx(2.75, abs=LEAF_M)


def test_trajectory_rejects_a_large_platform_nobody_walked_on():
    # a tall hall (6 m to the roof) with a 4 m x 3 m platform at 2.5 m: with enough headroom and area it
    # looks like a storey, but the scanner only walked on the ground floor
    building = Building().plate(0).walls(1, 60).plate(61, kind="ceiling")
    building.plate(25, 10, 10, 50, 40, kind="platform")
    without, _, _ = detect(building, min_storey_area_fraction=0.2)
    assert len(without.storeys) == 2
    with_walk, _, kind = detect(building, walk([0]), min_storey_area_fraction=0.2)
    assert [s.floor_z_m for s in with_walk.storeys] == pytest.approx([0.05], abs=LEAF_M / 2)
    assert not with_walk.is_floor[kind == "platform"].any()


def test_floor_walked_at_the_wrong_height_is_rejected():
    # storey 1 was "walked" 2.2 m above its floor: too high for a hand-held scanner
    trajectory = np.concatenate([walk([0]), walk([30], height_m=2.2)])
    result, _, kind = detect(Building().storeys([0, 30]), trajectory)
    assert [s.floor_z_m for s in result.storeys] == pytest.approx([0.05], abs=LEAF_M / 2)
    with pytest.raises(InvalidTrajectory, match="coordinate system"):
        detect(Building().storeys([0, 30]), walk([0, 30], height_m=1.5), trajectory_height_min_m=1.7,
               trajectory_height_max_m=1.8)


@pytest.mark.parametrize("with_trajectory", [False, True])
def test_half_height_landing_is_flagged_and_keeps_the_numbering(with_trajectory):
    # a 2 m2 landing at 1.5 m in the stair corner, open above
    building = Building().storeys([0, 30]).plate(14, 60, 40, 80, 50, kind="landing")
    ijk, orientation, kind = building.arrays()
    keep = ~((kind == "floor") & (ijk[:, 2] == 30) & (ijk[:, 0] >= 60) & (ijk[:, 1] >= 40))
    keep &= ~((kind == "ceiling") & (ijk[:, 2] == 27) & (ijk[:, 0] >= 60) & (ijk[:, 1] >= 40))
    trajectory = None
    if with_trajectory:
        trajectory = np.concatenate([walk([0, 30]), [[7.0, 4.5, 1.45 + 1.5], [7.2, 4.5, 1.45 + 1.5],
                                                     [7.4, 4.5, 1.45 + 1.5]]])
    result = detect_storeys(ijk[keep], orientation[keep], frame=FRAME, trajectory_local=trajectory,
                            cfg=StoreyConfig())
    assert [(s.number, s.landing) for s in result.storeys] == [(0, False), (0, True), (1, False)]
    assert result.storeys[1].floor_z_m == pytest.approx(1.45, abs=LEAF_M / 2)
    assert result.storeys[1].area_m2 == pytest.approx(2.0, rel=0.2)
    assert result.is_floor[kind[keep] == "landing"].all()
    # leaves of the landing still belong to storey 0
    assert np.all(result.leaf_storey[kind[keep] == "landing"] == 0)


def test_trajectory_off_the_building_is_an_invalid_trajectory():
    with pytest.raises(InvalidTrajectory, match="coordinate system"):
        detect(Building().storeys([0, 30]), walk([0, 30]) + [500.0, 0.0, 0.0])


def test_no_leaves_is_an_invalid_point_cloud():
    with pytest.raises(InvalidPointCloud):
        detect_storeys(np.empty((0, 3), np.int32), np.empty(0, np.int8), frame=FRAME, trajectory_local=None,
                       cfg=StoreyConfig())


def test_vertical_index_matches_a_brute_force_column_scan():
    rng = np.random.default_rng(0)
    ijk = np.unique(rng.integers(0, 6, (120, 3)), axis=0)
    index = VerticalIndex(ijk)
    for (i, j, k) in rng.integers(0, 6, (40, 3)).tolist():
        in_column = np.sort(ijk[(ijk[:, 0] == i) & (ijk[:, 1] == j), 2])
        col = np.array([(i - ijk[:, 0].min()) * index.shape[1] + (j - ijk[:, 1].min())])
        above, below = in_column[in_column > k], in_column[in_column < k]
        assert index.gap_above(col, k - index.k0)[0] == (above[0] - k if above.size else -1)
        assert index.gap_below(col, k - index.k0)[0] == (k - below[-1] if below.size else -1)


def test_level_band_stops_at_the_background():
    assert level_band(np.array([0, 5, 40, 100, 30, 5, 0]), 3, 2) == (2, 4)
    assert level_band(np.array([100, 90, 80, 70]), 0, 2) == (0, 2)


@pytest.mark.slow
def test_synthetic_building_storeys_floors_and_ceilings():
    from app.align import estimate_rotation, rotate_about_z
    from app.config import AlignConfig, NormalConfig
    from app.constants import LeafClass
    from app.enrich.normals import classify_orientation, leaf_normals
    from app.octree.build import build_full_leaves, frame_for
    from app.octree.neighbours import full_face_neighbours
    from app.synth import SUITE, generate

    scan = generate(SUITE["three_mixed"])  # 3 storeys, dropped ceilings, rotated 15 degrees
    shifted = scan.points - scan.points.min(axis=0)
    angle = estimate_rotation(shifted, AlignConfig())
    assert np.degrees(angle) == pytest.approx(15.0, abs=0.5)
    local = rotate_about_z(shifted, -angle, np.zeros(2))
    frame = frame_for(local.min(axis=0), local.max(axis=0), leaf_size_m=0.05, max_depth=21)
    full, point_leaf = build_full_leaves(local, frame, min_points_per_leaf=1)
    neighbours = full_face_neighbours(full.codes)
    normals, planarity = leaf_normals(full.counts, full.sum_xyz, full.sum_outer, neighbours)
    tolerances = NormalConfig()
    orientation = classify_orientation(normals, planarity > 0,
                                       horizontal_tolerance_deg=tolerances.horizontal_tolerance_deg,
                                       vertical_tolerance_deg=tolerances.vertical_tolerance_deg)
    trajectory = rotate_about_z(scan.trajectory - scan.points.min(axis=0), -angle, np.zeros(2))
    for walk_line in (trajectory, None):
        result = detect_storeys(full.ijk, orientation, frame=frame, trajectory_local=walk_line,
                                cfg=StoreyConfig())
        true_floor_z = scan.model.floor_z + scan.spec.offset_m[2] - scan.points[:, 2].min()
        assert [s.floor_z_m for s in result.storeys] == pytest.approx(true_floor_z, abs=0.03)
        for code, predicted in ((LeafClass.FLOOR, result.is_floor), (LeafClass.CEILING, result.is_ceiling)):
            truth, hit = scan.truth_class == code, predicted[point_leaf]
            f1 = 2 * np.sum(truth & hit) / (np.sum(truth) + np.sum(hit))
            assert f1 > 0.95


@pytest.mark.parametrize("with_trajectory", [False, True])
def test_a_dais_beside_the_floor_is_a_storey_of_its_own_a_table_over_it_is_not(with_trajectory):
    # a 3 m x 4 m dais 0.3 m up in one end of storey 0: solid, so no floor is scanned under it; a 3 m x 2 m
    # table top at 0.75 m stands over the scanned floor
    building = Building().storeys([0, 30]).plate(3, 50, 10, 80, 50, kind="dais")
    building.plate(7, 10, 20, 40, 40, kind="table")
    ijk, orientation, kind = building.arrays()
    keep = ~((kind == "floor") & (ijk[:, 2] == 0) & (ijk[:, 0] >= 50) & (ijk[:, 1] >= 10) & (ijk[:, 1] < 50))
    trajectory = None
    if with_trajectory:
        x = np.linspace(5.3, 7.7, 25)
        on_dais = np.column_stack([x, np.full_like(x, 3.0), np.full_like(x, 0.35 + 1.5)])
        trajectory = np.concatenate([walk([0, 30]), on_dais])
    result = detect_storeys(ijk[keep], orientation[keep], frame=FRAME, trajectory_local=trajectory,
                            cfg=StoreyConfig())
    assert [(s.number, s.landing) for s in result.storeys] == [(0, False), (1, False), (2, False)]
    assert [s.floor_z_m for s in result.storeys] == pytest.approx([0.05, 0.35, 3.05], abs=LEAF_M / 2)
    assert result.is_floor[kind[keep] == "dais"].mean() > 0.9
    assert not result.is_floor[kind[keep] == "table"].any()

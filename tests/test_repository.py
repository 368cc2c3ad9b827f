"""save_building / building_info / count_rows against the real PostGIS (binary COPY, one transaction)."""

from __future__ import annotations

import dataclasses
import re
import time

import numpy as np
import psycopg
import pytest
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError

from app.db import partitions, repository
from app.db.connection import transaction
from app.db.repository import building_info, count_rows, delete_building, save_building
from app.errors import NotFound
from app.octree.morton import decode, node_bounds
from app.octree.types import EmptyLeaves, FullLeaves, Octree, OctreeFrame

pytestmark = pytest.mark.db

SHA_A, SHA_B = "a" * 64, "b" * 64


def _save(url: str, octree: Octree, **overrides: object) -> int:
    arguments: dict[str, object] = {
        "name": "tiny",
        "organisation": "acme",
        "source_sha256": SHA_A,
        "point_count": 9,
        "origin_xyz": (100.0, 200.0, 3.0),
        "rotation_deg": 12.5,
        "octree": octree,
    }
    return save_building(url, **{**arguments, **overrides})  # type: ignore[arg-type]


def _random_octree(seed: int, n_full: int = 300, n_empty: int = 300, depth: int = 6) -> Octree:
    """Leaves at random codes and levels (they need not tile the cube: the database does not care)."""
    rng = np.random.default_rng(seed)
    codes = np.unique(rng.integers(0, 8**depth, size=n_full))
    levels = rng.integers(1, depth, size=n_empty).astype(np.int8)
    empty_codes = rng.integers(0, 8 ** levels.astype(np.int64))
    keys = np.unique(np.stack([levels, empty_codes], axis=1), axis=0)  # the key is (occupied, level, code)
    frame = OctreeFrame(origin=rng.normal(size=3), leaf_size_m=0.25, depth=depth)
    full = FullLeaves(
        codes=codes,
        ijk=decode(codes),
        counts=rng.integers(1, 50, size=codes.size),
        sum_xyz=np.zeros((codes.size, 3)),
        sum_outer=np.zeros((codes.size, 6)),
    )
    return Octree(
        frame,
        full,
        EmptyLeaves(codes=keys[:, 1], levels=keys[:, 0].astype(np.int8)),
        np.zeros(0, dtype=np.int64),
    )


def _leaf_boxes(url: str, building_id: int) -> dict[tuple[int, int], tuple[float, ...]]:
    with psycopg.connect(url) as conn:
        rows = conn.execute(
            "SELECT level, code, ST_XMin(b), ST_YMin(b), ST_ZMin(b), ST_XMax(b), ST_YMax(b), ST_ZMax(b) "
            "FROM (SELECT level, code, Box3D(geom) AS b FROM octonav.leaves WHERE building_id = %s) AS t",
            (building_id,),
        ).fetchall()
    return {(int(r[0]), int(r[1])): tuple(r[2:]) for r in rows}


def test_save_writes_full_and_empty_leaves_with_their_boxes(clean_db: str, tiny_octree: Octree) -> None:
    building_id = _save(
        clean_db, tiny_octree, storeys=[{"number": 0, "floor_z": 0.5, "area_m2": np.float64(3)}]
    )
    info = building_info(clean_db, building_id)
    assert (info["full_leaf_count"], info["empty_leaf_count"], info["storey_count"]) == (3, 19, 1)
    assert (info["root_x"], info["root_y"], info["root_z"], info["depth"]) == (-1.0, 2.0, 0.5, 2)
    boxes = _leaf_boxes(clean_db, building_id)
    levels = np.concatenate([np.full(3, 2), tiny_octree.empty.levels])
    codes = np.concatenate([tiny_octree.full.codes, tiny_octree.empty.codes])
    mins, maxs = node_bounds(codes, levels, tiny_octree.frame)
    expected = {
        (int(lv), int(c)): tuple(np.concatenate([lo, hi]))
        for lv, c, lo, hi in zip(levels, codes, mins, maxs, strict=True)
    }
    assert boxes == expected
    # by hand: full leaf 9 = cell (3, 0, 0) of 0.5 m; empty octant 5 = level-1 cell (1, 0, 1) of 1 m
    assert boxes[(2, 9)] == (0.5, 2.0, 0.5, 1.0, 2.5, 1.0)
    assert boxes[(1, 5)] == (0.0, 2.0, 1.5, 1.0, 3.0, 2.5)
    volume = sum(np.prod(np.subtract(b[3:], b[:3])) for b in boxes.values())
    assert volume == pytest.approx(tiny_octree.frame.root_side_m**3)  # the hand-built leaves tile the cube


def test_resaving_the_same_file_replaces_its_rows(clean_db: str, tiny_octree: Octree) -> None:
    first = _save(clean_db, tiny_octree, stairs=[{"id": 1, "bottom_z": 0.0, "top_z": 3.0}])
    fewer = dataclasses.replace(
        tiny_octree, empty=EmptyLeaves(tiny_octree.empty.codes[:5], tiny_octree.empty.levels[:5])
    )
    second = _save(clean_db, fewer, name="renamed")
    assert second == first
    assert count_rows(clean_db) == {"buildings": 1, "leaves": 8, "storeys": 0, "stairs": 0}
    assert building_info(clean_db, first)["name"] == "renamed"
    other = _save(clean_db, tiny_octree, organisation="other")  # same file, another organisation
    assert other != first and count_rows(clean_db)["leaves"] == 8 + 22


def test_resaving_keeps_the_georeference_unless_a_new_one_is_given(
    clean_db: str, tiny_octree: Octree
) -> None:
    from app.db.georef_repository import get_georeference, set_georeference

    building = _save(clean_db, tiny_octree)
    record = {"epsg": 28992, "scale": 1.0, "rotation_deg": 3.0, "translation": [1.0, 2.0, 3.0]}
    set_georeference(clean_db, "acme", building, record)
    assert _save(clean_db, tiny_octree) == building  # re-processing the same file
    assert get_georeference(clean_db, "acme", building) == record
    _save(clean_db, tiny_octree, georeference={"epsg": 4326}, srid=4326)
    assert get_georeference(clean_db, "acme", building) == {"epsg": 4326}


def test_leaf_attributes_round_trip_with_nulls(clean_db: str, tiny_octree: Octree) -> None:
    normals = np.array([[0.0, 0.0, 1.0], [np.nan, np.nan, np.nan], [1.0, 0.0, 0.0]])
    building_id = _save(
        clean_db,
        tiny_octree,
        leaf_class=np.array([64, 66, 68]),
        leaf_storey=np.array([0, -1, 1]),
        leaf_normals=normals,
    )
    with psycopg.connect(clean_db) as conn:
        rows = conn.execute(
            "SELECT code, occupied, point_count, class, storey, nx, ny, nz FROM octonav.leaves "
            "WHERE building_id = %s AND level = 2 ORDER BY occupied DESC, code",
            (building_id,),
        ).fetchall()
    assert rows[:3] == [
        (0, True, 3, 64, 0, 0.0, 0.0, 1.0),
        (7, True, 1, 66, None, None, None, None),
        (9, True, 5, 68, 1, 1.0, 0.0, 0.0),
    ]
    assert all(row[1:5] == (False, 0, 1, None) and row[5] is None for row in rows[3:])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_box_query_returns_exactly_the_intersecting_leaves(clean_db: str, seed: int) -> None:
    octree = _random_octree(seed)
    building_id = _save(clean_db, octree)
    levels = np.concatenate([np.full(len(octree.full), octree.frame.depth), octree.empty.levels])
    codes = np.concatenate([octree.full.codes, octree.empty.codes])
    mins, maxs = node_bounds(codes, levels, octree.frame)
    rng = np.random.default_rng(seed + 100)
    side = octree.frame.root_side_m
    with psycopg.connect(clean_db) as conn:
        for _ in range(10):
            # corners a third of a leaf off the grid: no leaf face coincides with the query box
            lo = octree.frame.origin + (rng.integers(0, 48, size=3) + 1 / 3) * octree.frame.leaf_size_m
            hi = lo + rng.uniform(0.1, side / 3, size=3)
            found = conn.execute(
                "SELECT level, code FROM octonav.leaves WHERE building_id = %s "
                "AND geom &&& ST_3DMakeBox(ST_MakePoint(%s, %s, %s), ST_MakePoint(%s, %s, %s))",
                (building_id, *lo.tolist(), *hi.tolist()),
            ).fetchall()
            hit = np.all((mins <= hi) & (maxs >= lo), axis=1)
            assert {(int(a), int(b)) for a, b in found} == set(
                zip(levels[hit].tolist(), codes[hit].tolist(), strict=True)
            )


def test_failure_inside_the_transaction_leaves_the_database_as_it_was(
    clean_db: str, tiny_octree: Octree
) -> None:
    duplicate_stairs = [{"id": 0, "bottom_z": 0.0, "top_z": 3.0}, {"id": 0, "bottom_z": 3.0, "top_z": 6.0}]
    with pytest.raises(IntegrityError):  # raised after the building and leaves were written
        _save(clean_db, tiny_octree, stairs=duplicate_stairs)
    assert set(count_rows(clean_db).values()) == {0}
    building_id = _save(clean_db, tiny_octree)
    with pytest.raises(IntegrityError):
        _save(clean_db, _random_octree(4), stairs=duplicate_stairs, name="broken")
    assert count_rows(clean_db) == {"buildings": 1, "leaves": 22, "storeys": 0, "stairs": 0}
    assert building_info(clean_db, building_id)["name"] == "tiny"


def test_per_leaf_arrays_of_the_wrong_length_are_rejected(clean_db: str, tiny_octree: Octree) -> None:
    with pytest.raises(ValueError, match="leaf_class"):
        _save(clean_db, tiny_octree, leaf_class=np.ones(2, dtype=np.int16))
    with pytest.raises(ValueError, match="leaf_normals"):
        _save(clean_db, tiny_octree, leaf_normals=np.ones((3, 2)))
    assert set(count_rows(clean_db).values()) == {0}


def test_stair_footprint_ring_is_stored_as_polygon(clean_db: str, tiny_octree: Octree) -> None:
    stair = {
        "id": 3,
        "bottom_z": 0.0,
        "top_z": 2.8,
        "footprint": np.array([[0, 0], [1, 0], [1, 3], [0, 3]]),
        "direction": "+y",
        "riser_m": np.float64(0.175),
        "bottom_storey": 0,
        "top_storey": 1,
        "extra": 1,
    }
    building_id = _save(clean_db, tiny_octree, stairs=[stair])
    with psycopg.connect(clean_db) as conn:
        row = conn.execute(
            "SELECT ST_Area(footprint), ST_SRID(footprint), direction, riser_m, tread_m "
            "FROM octonav.stairs WHERE building_id = %s AND id = 3",
            (building_id,),
        ).fetchone()
    assert row == (3.0, 0, "+y", 0.175, None)


def test_deleting_a_building_drops_its_rows_and_partition(clean_db: str, tiny_octree: Octree) -> None:
    kept = _save(clean_db, tiny_octree)
    dropped = _save(clean_db, tiny_octree, source_sha256=SHA_B, storeys=[{"number": 0, "floor_z": 0.0}])
    delete_building(clean_db, dropped)
    assert count_rows(clean_db) == {"buildings": 1, "leaves": 22, "storeys": 0, "stairs": 0}
    with psycopg.connect(clean_db) as conn:
        assert conn.execute(
            "SELECT to_regclass(%s), to_regclass(%s)", (f"octonav.leaves_{dropped}", f"octonav.leaves_{kept}")
        ).fetchone() == (None, f"octonav.leaves_{kept}")


def test_unknown_building_is_not_found(clean_db: str) -> None:
    with pytest.raises(NotFound, match="12345"):
        building_info(clean_db, 12345)
    with pytest.raises(NotFound, match="12345"):
        delete_building(clean_db, 12345)


def test_a_landing_shares_the_number_of_the_storey_below(clean_db: str, tiny_octree: Octree) -> None:
    storeys = [
        {"number": 0, "floor_z": 0.0},
        {"number": 0, "floor_z": 1.5, "landing": True},
        {"number": 1, "floor_z": 3.0},
    ]
    building_id = _save(clean_db, tiny_octree, storeys=storeys)
    with transaction(clean_db) as connection:
        rows = connection.execute(
            text(
                "SELECT position, number, landing FROM octonav.storeys WHERE building_id = :b "
                "ORDER BY position"
            ),
            {"b": building_id},
        ).all()
    assert [tuple(r) for r in rows] == [(0, 0, False), (1, 0, True), (2, 1, False)]


def _staging_tables(url: str) -> list[str]:
    """Staging and retired tables (none is left once a save has returned)."""
    marks = (partitions.STAGING_MARK, partitions.RETIRED_MARK)
    with psycopg.connect(url) as conn:
        rows = conn.execute(
            "SELECT relname FROM pg_class WHERE relnamespace = 'octonav'::regnamespace "
            "AND (relname LIKE %s OR relname LIKE %s)",
            tuple("%" + mark.replace("_", r"\_") + "%" for mark in marks),
        ).fetchall()
    return sorted(row[0] for row in rows)


def test_a_failed_save_leaves_no_staged_partition(clean_db: str, tiny_octree: Octree) -> None:
    duplicate_stairs = [{"id": 0, "bottom_z": 0.0, "top_z": 3.0}, {"id": 0, "bottom_z": 3.0, "top_z": 6.0}]
    with pytest.raises(IntegrityError):  # after the leaves were staged and indexed on other connections
        _save(clean_db, tiny_octree, stairs=duplicate_stairs)
    assert _staging_tables(clean_db) == []
    assert set(count_rows(clean_db).values()) == {0}
    _save(clean_db, tiny_octree)
    assert _staging_tables(clean_db) == []


def test_readers_see_nothing_of_a_building_until_its_transaction_commits(
    clean_db: str, tiny_octree: Octree, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: dict[str, object] = {}
    swap_in = repository._swap_in

    def look_then_swap(connection, building_id, staged):  # type: ignore[no-untyped-def]
        # the leaves are loaded, committed and indexed on other connections; the rest is written but open
        seen["counts"] = count_rows(clean_db)
        seen["staged"] = _staging_tables(clean_db)
        return swap_in(connection, building_id, staged)

    monkeypatch.setattr(repository, "_swap_in", look_then_swap)
    building_id = _save(clean_db, tiny_octree, stairs=[{"id": 1, "bottom_z": 0.0, "top_z": 3.0}])
    assert seen["counts"] == {"buildings": 0, "leaves": 0, "storeys": 0, "stairs": 0}
    staged = seen["staged"]
    assert isinstance(staged, list) and len(staged) == 2
    assert [name.split(partitions.STAGING_MARK)[0] for name in staged] == [
        f"leaves_{building_id}_empty",
        f"leaves_{building_id}_full",
    ]
    assert count_rows(clean_db) == {"buildings": 1, "leaves": 22, "storeys": 0, "stairs": 1}
    assert _staging_tables(clean_db) == []
    # saving it again: readers see all of the old building until the new one commits
    fewer = dataclasses.replace(
        tiny_octree, empty=EmptyLeaves(tiny_octree.empty.codes[:5], tiny_octree.empty.levels[:5])
    )
    assert _save(clean_db, fewer) == building_id
    assert seen["counts"] == {"buildings": 1, "leaves": 22, "storeys": 0, "stairs": 1}
    assert count_rows(clean_db) == {"buildings": 1, "leaves": 8, "storeys": 0, "stairs": 0}
    assert _staging_tables(clean_db) == []


def test_a_save_that_lost_its_reserved_id_saves_again_under_the_existing_one(
    clean_db: str, tiny_octree: Octree, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = _save(clean_db, tiny_octree)
    lookup = repository._building_id_for
    calls: list[int] = []

    def stale_then_real(url: str, organisation: str, source_sha256: str) -> int:
        # the first look-up happens "before" the other save inserted the row: it reserves a fresh id
        calls.append(1)
        if len(calls) == 1:
            return lookup(url, organisation, "f" * 64)
        return lookup(url, organisation, source_sha256)

    monkeypatch.setattr(repository, "_building_id_for", stale_then_real)
    again = _save(clean_db, _random_octree(3), name="again")
    assert again == first and len(calls) == 2
    assert count_rows(clean_db)["buildings"] == 1
    assert building_info(clean_db, first)["name"] == "again"
    assert _staging_tables(clean_db) == []


def test_staged_partitions_of_dead_saves_are_dropped_once_stale(clean_db: str, tiny_octree: Octree) -> None:
    old = int(time.time()) - partitions.STAGING_MAX_AGE_S - 60
    stale = [
        f"leaves_999_full{partitions.STAGING_MARK}{old}_0badc0de",
        f"graph_edges_999{partitions.STAGING_MARK}{old}_0badc0de",
        f"leaves_stage_997_{old}_0badc0de",  # named by saves before the leaves were split
    ]
    stale.append(f"graph_nodes_996{partitions.RETIRED_MARK}{int(time.time()) - 60}_0badc0de")  # nobody's
    recent = f"leaves_998_empty{partitions.STAGING_MARK}{int(time.time()) - 60}_0badc0de"
    with psycopg.connect(clean_db) as conn:
        for name in (*stale, recent):
            conn.execute(f"CREATE TABLE octonav.{name} (LIKE octonav.leaves)")
    _save(clean_db, tiny_octree)
    assert _staging_tables(clean_db) == [recent]  # a save may still be loading it
    with psycopg.connect(clean_db) as conn:
        conn.execute(f"DROP TABLE octonav.{recent}")


def _attached(url: str, parent: str) -> list[tuple[str, str, list[str]]]:
    """(name, bound, index names) of the partitions of ``octonav.<parent>``."""
    with psycopg.connect(url) as conn:
        rows = conn.execute(
            "SELECT c.relname, pg_get_expr(c.relpartbound, c.oid), "
            "array(SELECT x.indexrelid::regclass::text FROM pg_index x WHERE x.indrelid = c.oid ORDER BY 1) "
            "FROM pg_inherits i JOIN pg_class c ON c.oid = i.inhrelid WHERE i.inhparent = %s::regclass "
            "ORDER BY 1",
            (f"octonav.{parent}",),
        ).fetchall()
    return [(name, bound, list(indexes)) for name, bound, indexes in rows]


def test_a_building_s_leaves_are_its_full_and_empty_partitions_indexed_before_the_swap(
    clean_db: str, tiny_octree: Octree
) -> None:
    for _ in range(2):  # saving again replaces both, and drops the old ones
        building_id = _save(clean_db, tiny_octree)
        assert _staging_tables(clean_db) == []
        parts = _attached(clean_db, f"leaves_{building_id}")
        assert [(name, bound) for name, bound, _ in parts] == [
            (f"leaves_{building_id}_empty", "FOR VALUES IN (false)"),
            (f"leaves_{building_id}_full", "FOR VALUES IN (true)"),
        ]
        # the staged indexes (named with the save's token) are the ones attached: none was built in the
        # building's transaction, which would have named its own
        for name, _, indexes in parts:
            assert len(indexes) == 2
            assert all(re.fullmatch(rf"octonav\.{name}_[0-9a-f]{{8}}_(pkey|geom_idx)", i) for i in indexes)
    with psycopg.connect(clean_db) as conn:
        counts = conn.execute(
            f"SELECT (SELECT count(*) FROM octonav.leaves_{building_id}_full), "
            f"(SELECT count(*) FROM octonav.leaves_{building_id}_empty)"
        ).fetchone()
    assert counts == (3, 19)


@pytest.mark.parametrize("occupied", [True, False])
@pytest.mark.parametrize("with_z", [False, True])
def test_leaves_in_a_footprint_are_those_whose_box_meets_it(
    clean_db: str, occupied: bool, with_z: bool
) -> None:
    import shapely

    from app.db.feature_repository import leaves_page

    octree = _random_octree(7)
    building_id = _save(clean_db, octree)
    if occupied:
        codes, levels = octree.full.codes, np.full(len(octree.full), octree.frame.depth)
    else:
        codes, levels = octree.empty.codes, octree.empty.levels
    mins, maxs = node_bounds(codes, levels, octree.frame)
    rng = np.random.default_rng(11)
    side = octree.frame.root_side_m
    for _ in range(5):
        # a turned square inside the root cube's footprint, and a z band a third of a leaf off the grid
        centre = octree.frame.origin[:2] + rng.uniform(0.3, 0.7, size=2) * side
        angle, half = rng.uniform(0, np.pi / 2), rng.uniform(0.1, 0.3) * side
        corners = centre + half * np.array(
            [[np.cos(angle + k * np.pi / 2), np.sin(angle + k * np.pi / 2)] for k in range(4)]
        )
        z0 = octree.frame.origin[2] + (rng.integers(0, 40) + 1 / 3) * octree.frame.leaf_size_m
        z_range = (z0, z0 + rng.uniform(0.2, side / 3)) if with_z else None
        page = leaves_page(
            clean_db, building_id, occupied=occupied, leaf_class=None, storey=None,
            footprint_xy=corners, z_range=z_range, after=None, limit=100_000,
        )  # fmt: skip
        area = shapely.Polygon(corners)
        meets = shapely.intersects(area, shapely.box(mins[:, 0], mins[:, 1], maxs[:, 0], maxs[:, 1]))
        if z_range is not None:
            meets &= (maxs[:, 2] >= z_range[0]) & (mins[:, 2] <= z_range[1])
        assert set(zip(page["level"].tolist(), page["code"].tolist(), strict=True)) == set(
            zip(levels[meets].tolist(), codes[meets].tolist(), strict=True)
        )
        assert meets.any()

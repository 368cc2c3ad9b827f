"""Analysts' SQL functions (migrations/sql/): Morton decoding and leaf boxes agree with
app.octree.morton."""

from __future__ import annotations

import numpy as np
import psycopg
import pytest

from app.constants import CLASS_NAMES
from app.db.repository import save_building
from app.octree.morton import decode, node_bounds
from app.octree.types import Octree

pytestmark = pytest.mark.db


def test_decode_code_matches_python_on_random_codes(database_url: str) -> None:
    rng = np.random.default_rng(7)
    levels = rng.integers(0, 22, size=500)
    codes = rng.integers(0, 2**62, size=500, dtype=np.int64) & ((np.int64(1) << (3 * levels)) - 1)
    with psycopg.connect(database_url) as conn:
        rows = conn.execute(
            "SELECT d.i, d.j, d.k FROM unnest(%s::bigint[], %s::int[]) WITH ORDINALITY AS t(code, level, n) "
            "CROSS JOIN LATERAL octonav.decode_code(t.code, t.level) AS d ORDER BY t.n",
            (codes.tolist(), levels.tolist()),
        ).fetchall()
    np.testing.assert_array_equal(np.array(rows), decode(codes))


@pytest.mark.parametrize(("code", "level"), [(8, 1), (-1, 3), (0, 22)])
def test_decode_code_rejects_codes_that_do_not_fit_their_level(
    database_url: str, code: int, level: int
) -> None:
    with psycopg.connect(database_url) as conn, pytest.raises(psycopg.errors.RaiseException):
        conn.execute("SELECT * FROM octonav.decode_code(%s, %s)", (code, level))


def test_leaf_box_and_solid_match_node_bounds(clean_db: str, tiny_octree: Octree) -> None:
    building_id = save_building(
        clean_db,
        name="t",
        organisation="o",
        source_sha256="c" * 64,
        point_count=9,
        origin_xyz=(0, 0, 0),
        rotation_deg=0,
        octree=tiny_octree,
    )
    codes, levels = np.array([9, 5, 0, 63]), np.array([2, 1, 0, 2])  # stored or not: any node has a box
    with psycopg.connect(clean_db) as conn:
        rows = conn.execute(
            "SELECT ST_XMin(b), ST_YMin(b), ST_ZMin(b), ST_XMax(b), ST_YMax(b), ST_ZMax(b), "
            "GeometryType(s), ST_NumGeometries(s), Box3D(s)::text = b::text "
            "FROM unnest(%s::bigint[], %s::int[]) WITH ORDINALITY AS t(code, level, n) "
            "CROSS JOIN LATERAL (SELECT octonav.leaf_box(%s, t.code, t.level) AS b, "
            "                           octonav.leaf_solid(%s, t.code, t.level) AS s) AS q "
            "ORDER BY t.n",
            (codes.tolist(), levels.tolist(), building_id, building_id),
        ).fetchall()
    mins, maxs = node_bounds(codes, levels, tiny_octree.frame)
    np.testing.assert_allclose(np.array([r[:6] for r in rows], dtype=float), np.hstack([mins, maxs]))
    assert {r[6:] for r in rows} == {("POLYHEDRALSURFACE", 6, True)}


def test_class_name_view_matches_the_constants(database_url: str) -> None:
    with psycopg.connect(database_url) as conn:
        rows = conn.execute("SELECT class, name FROM octonav.leaf_class_names").fetchall()
    assert dict(rows) == CLASS_NAMES

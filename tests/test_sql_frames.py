"""Analysts' tables in one frame: a turned and shifted building's leaves, graph and stairs meet in SQL, in
input coordinates and, once georeferenced, in the world CRS with its real SRID."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import psycopg
import pytest

from app import pipeline
from app.constants import LeafClass
from app.db import georef_repository
from app.georef import georeference
from app.synth import BuildingSpec, generate, write_scan

pytestmark = [pytest.mark.db, pytest.mark.slow]

ORG = "frames-tests"
#: turned by 25 degrees and placed in a national grid, so local, input and world frames all differ
SPEC = BuildingSpec(
    storeys=2,
    furniture_density=0.0,
    pillars=False,
    rotation_deg=25.0,
    offset_m=(85000.0, 445000.0, 2.0),
    seed=5,
)
RD_NEW = 28992
#: the surveyed transform input -> RD New the control points are made from
SCALE, THETA_DEG, SHIFT = 1.0002, 12.0, np.array([164000.0, 10000.0, 1.5])

STAIR_LEAVES_IN_FOOTPRINT = """
SELECT s.stair_id, count(l.code) FILTER (WHERE ST_Intersects(ST_Force2D(l.{centre}), s.{footprint}))
FROM octonav.v_stairs AS s
JOIN octonav.v_leaves_labelled AS l ON l.building_id = s.building_id AND l.class_name = 'stair'
WHERE s.building_id = %s GROUP BY s.stair_id ORDER BY s.stair_id
"""


def _rows(url: str, sql: str, params: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    with psycopg.connect(url) as conn:
        return conn.execute(sql, params).fetchall()


def _to_world(xyz: np.ndarray) -> np.ndarray:
    t = math.radians(THETA_DEG)
    rotation = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    return np.c_[SCALE * xyz[:, :2] @ rotation.T + SHIFT[:2], xyz[:, 2] + SHIFT[2]]


@pytest.fixture(scope="module")
def building(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, int, Any]:
    work = tmp_path_factory.mktemp("frames")
    write_scan(generate(SPEC), work / "turned.laz")
    result = pipeline.process(work / "turned.laz", work / "out", database_url=database_url, organisation=ORG)
    assert result.building_id is not None and result.summary["stairs"]
    return database_url, result.building_id, result


def test_a_stair_footprint_holds_its_own_stair_leaves_in_input_coordinates(building) -> None:
    url, building_id, result = building
    counts = _rows(url, STAIR_LEAVES_IN_FOOTPRINT.format(centre="centre_input", footprint="footprint"),
                   (building_id,))
    assert len(counts) == len(result.summary["stairs"])
    assert all(n > 20 for _, n in counts), counts
    # the stored leaf geometry is in the local frame: the same join on it finds nothing (what the input
    # columns are for)
    local = _rows(
        url, STAIR_LEAVES_IN_FOOTPRINT.format(centre="centre", footprint="footprint"), (building_id,)
    )
    assert all(n == 0 for _, n in local), local


def test_input_columns_are_the_pipelines_input_coordinates(building) -> None:
    url, building_id, result = building
    rows = _rows(url, "SELECT ST_X(geom), ST_Y(geom), ST_Z(geom), ST_X(geom_input), ST_Y(geom_input), "
                 "ST_Z(geom_input), ST_SRID(geom_input) FROM octonav.v_graph_nodes WHERE building_id = %s "
                 "ORDER BY node_id LIMIT 200", (building_id,))
    table = np.array([r[:6] for r in rows], np.float64)
    np.testing.assert_allclose(table[:, 3:], result.frame.to_input(table[:, :3]), atol=1e-6)
    assert {r[6] for r in rows} == {0}
    world = _rows(url, "SELECT count(*) FROM octonav.v_graph_nodes WHERE building_id = %s "
                  "AND geom_world IS NOT NULL", (building_id,))
    assert world == [(0,)]  # not georeferenced yet


def test_after_georeferencing_the_join_holds_in_the_world_crs_with_its_srid(building) -> None:
    url, building_id, result = building
    corners = np.array(result.summary["stairs"][0]["footprint"], np.float64)[:4]
    lo = corners.min(axis=0)
    control_input = np.array([[lo[0], lo[1], 2.0], [lo[0] + 20, lo[1], 2.5], [lo[0], lo[1] + 15, 5.0],
                              [lo[0] + 12, lo[1] + 9, 3.0]])
    record = georeference([{"input": i.tolist(), "world": w.tolist()}
                           for i, w in zip(control_input, _to_world(control_input), strict=True)], RD_NEW)
    georef_repository.set_georeference(url, ORG, building_id, record)

    before = _rows(url, STAIR_LEAVES_IN_FOOTPRINT.format(centre="centre_input", footprint="footprint"),
                   (building_id,))
    after = _rows(url, STAIR_LEAVES_IN_FOOTPRINT.format(centre="centre_world", footprint="footprint_world"),
                  (building_id,))
    assert after == before and all(n > 20 for _, n in after)
    srids = _rows(url, "SELECT DISTINCT ST_SRID(centre_world) FROM octonav.v_leaves_labelled "
                  "WHERE building_id = %s", (building_id,))
    assert srids == [(RD_NEW,)]
    rows = _rows(url, "SELECT ST_X(geom_input), ST_Y(geom_input), ST_Z(geom_input), ST_X(geom_world), "
                 "ST_Y(geom_world), ST_Z(geom_world) FROM octonav.v_graph_nodes WHERE building_id = %s "
                 "LIMIT 200", (building_id,))
    table = np.array(rows, np.float64)
    np.testing.assert_allclose(table[:, 3:], _to_world(table[:, :3]), atol=1e-3)
    edges = _rows(url, "SELECT count(*), count(*) FILTER (WHERE ST_SRID(geom_world) = %s) "
                  "FROM octonav.v_graph_edges WHERE building_id = %s", (RD_NEW, building_id))
    assert edges[0][0] > 0 and edges[0][0] == edges[0][1]
    assert int(np.count_nonzero(result.enrichment.leaf_class == LeafClass.STAIR)) >= sum(n for _, n in after)

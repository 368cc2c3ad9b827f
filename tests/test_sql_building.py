"""A processed synthetic building with an exterior door: analysts' views and role, exits, IndoorGML and the
georeference endpoints, against the real database and the pipeline's own results."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import psycopg
import pytest
import xmlschema
from api_support import public_id, running_server
from lxml import etree

from app import pipeline
from app.api.georeference import building_exits
from app.constants import CLASS_NAMES, MAX_RISER_M, MIN_STAIR_WIDTH_M, MIN_TREAD_M
from app.db import georef_repository, key_repository
from app.db.graph_repository import load_graph
from app.errors import NotFound
from app.graph.types import NODE_FLOOR
from app.octree.morton import decode, node_bounds
from app.outputs.indoorgml import CORE_NS, indoorgml_document
from app.synth import BuildingSpec, generate, write_scan
from app.synth.geometry import DOOR_HEIGHT_M, EXTERIOR_WALL_M

pytestmark = [pytest.mark.db, pytest.mark.slow]

ORG = "sql-tests"
#: an unfurnished two-storey building, not rotated, so scan and local frame share their axes
SPEC = BuildingSpec(storeys=2, furniture_density=0.0, pillars=False, seed=3)
#: the exterior door cut into the south wall of storey 0 (x range) [m]
DOOR_X_M = (5.0, 6.2)
SCHEMA_PATH = Path(__file__).parent / "data/schemas/net/opengis/indoorgml/core/v_1_0/indoorgmlcore.xsd"


@dataclasses.dataclass
class Building:
    url: str
    id: int
    result: pipeline.ProcessResult


def _rows(url: str, sql: str, params: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    with psycopg.connect(url) as conn:
        return conn.execute(sql, params).fetchall()


@pytest.fixture(scope="module")
def building(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Building:
    scan = generate(SPEC)
    # an opening through the south exterior wall of storey 0: its inner face is not scanned there
    x, y, z = scan.points.T
    door = (
        (x > DOOR_X_M[0])
        & (x < DOOR_X_M[1])
        & (y < EXTERIOR_WALL_M + 0.06)
        & (z > 0.03)
        & (z < DOOR_HEIGHT_M)
    )
    keep = ~door
    scan = dataclasses.replace(
        scan,
        points=scan.points[keep],
        truth_class=scan.truth_class[keep],
        truth_storey=scan.truth_storey[keep],
        truth_flight=scan.truth_flight[keep],
        truth_landing=scan.truth_landing[keep],
    )
    work = tmp_path_factory.mktemp("sql_building")
    write_scan(scan, work / "door.laz")
    result = pipeline.process(work / "door.laz", work / "out", database_url=database_url, organisation=ORG)
    assert result.building_id is not None
    return Building(database_url, result.building_id, result)


def test_v_storeys_match_the_summary(building: Building) -> None:
    rows = _rows(
        building.url,
        "SELECT number, floor_z, ceiling_z, landing, area_m2, clear_height_m "
        "FROM octonav.v_storeys WHERE building_id = %s ORDER BY position",
        (building.id,),
    )
    expected = building.result.summary["storeys"]
    assert [r[:5] for r in rows] == [
        (s["number"], s["floor_z"], s["ceiling_z"], s["landing"], s["area_m2"]) for s in expected
    ]
    assert [r[5] for r in rows] == pytest.approx([s["ceiling_z"] - s["floor_z"] for s in expected])


def test_v_stairs_match_the_summary_and_the_bouwbesluit_check(building: Building) -> None:
    rows = _rows(
        building.url,
        "SELECT stair_id, bottom_storey, top_storey, rise_m, riser_m, tread_m, width_m, "
        "meets_bouwbesluit, footprint_m2 FROM octonav.v_stairs WHERE building_id = %s ORDER BY stair_id",
        (building.id,),
    )
    stairs = building.result.summary["stairs"]
    assert len(rows) == len(stairs) >= 1
    for row, stair in zip(rows, stairs, strict=True):
        assert row[:3] == (stair["id"], stair["bottom_storey"], stair["top_storey"])
        assert row[3] == pytest.approx(stair["top_z"] - stair["bottom_z"])
        assert row[7] == (
            stair["riser_m"] <= MAX_RISER_M
            and stair["tread_m"] >= MIN_TREAD_M
            and stair["width_m"] >= MIN_STAIR_WIDTH_M
        )
        ring = np.array(stair["footprint"])
        shoelace = 0.5 * abs(np.dot(ring[:-1, 0], ring[1:, 1]) - np.dot(ring[1:, 0], ring[:-1, 1]))
        assert row[8] == pytest.approx(shoelace, rel=1e-3)


def test_v_walkable_area_per_storey_matches_the_graph(building: Building) -> None:
    graph = building.result.graph
    rows = _rows(
        building.url,
        "SELECT storey, walkable_area_m2, floor_nodes FROM octonav.v_walkable_area_per_storey "
        "WHERE building_id = %s ORDER BY storey",
        (building.id,),
    )
    floors = [r for r in graph.clearance_rasters if r.kind == NODE_FLOOR]
    expected = {r.storey: int((r.clearance_m > 0).sum()) * r.cell_m**2 for r in floors}
    assert [r[0] for r in rows] == sorted(expected)
    for storey, area, nodes in rows:
        assert area == pytest.approx(expected[storey]) and area > 50.0
        assert nodes == int(((graph.node_kind == NODE_FLOOR) & (graph.node_storey == storey)).sum())


def test_v_leaves_labelled_counts_classes_and_carries_the_leaf_box(building: Building) -> None:
    rows = _rows(
        building.url,
        "SELECT class_name, count(*) FROM octonav.v_leaves_labelled WHERE building_id = %s "
        "GROUP BY class_name",
        (building.id,),
    )
    leaf_class = building.result.enrichment.leaf_class
    expected = {
        CLASS_NAMES[int(c)]: int(n) for c, n in zip(*np.unique(leaf_class, return_counts=True), strict=True)
    }
    assert dict(rows) == expected
    octree = building.result.octree
    pick = np.random.default_rng(0).choice(len(octree.full), 5, replace=False)
    codes = octree.full.codes[pick]
    got = _rows(
        building.url,
        "SELECT code, GeometryType(geom), ST_X(centre), ST_Y(centre), ST_Z(centre) "
        "FROM octonav.v_leaves_labelled WHERE building_id = %s AND code = ANY(%s) ORDER BY code",
        (building.id, codes.tolist()),
    )
    lo, hi = node_bounds(np.sort(codes), np.full(5, octree.frame.depth), octree.frame)
    assert {g[1] for g in got} == {"POLYHEDRALSURFACE"}
    np.testing.assert_allclose(np.array([g[2:] for g in got]), (lo + hi) / 2, atol=1e-4)


def test_encode_code_inverts_decode_code_and_paths_read_root_first(database_url: str) -> None:
    rng = np.random.default_rng(5)
    levels = rng.integers(0, 22, 200)
    codes = rng.integers(0, 2**62, 200, dtype=np.int64) & ((np.int64(1) << (3 * levels)) - 1)
    ijk = decode(codes)
    rows = _rows(
        database_url,
        "SELECT octonav.encode_code(t.i, t.j, t.k, t.level) FROM unnest(%s::int[], "
        "%s::int[], %s::int[], %s::int[]) WITH ORDINALITY AS t(i, j, k, level, n) ORDER BY t.n",
        (*(ijk[:, a].tolist() for a in range(3)), levels.tolist()),
    )
    np.testing.assert_array_equal([r[0] for r in rows], codes)
    assert _rows(
        database_url, "SELECT octonav.code_path(%s, 3), octonav.code_ancestor(%s, 3, 1)", (0o507, 0o507)
    ) == [("507", 5)]


def test_the_analyst_role_reads_but_cannot_write(building: Building) -> None:
    with psycopg.connect(building.url, autocommit=True) as conn:
        conn.execute("SET ROLE octonav_analyst")
        assert (
            conn.execute(
                "SELECT count(*) FROM octonav.v_storeys WHERE building_id = %s", (building.id,)
            ).fetchone()[0]
            >= 2
        )
        assert (
            conn.execute(
                "SELECT count(*) FROM octonav.leaves WHERE building_id = %s", (building.id,)
            ).fetchone()[0]
            > 0
        )
        for statement in (
            "UPDATE octonav.buildings SET name = 'x'",
            "DELETE FROM octonav.leaves",
            "INSERT INTO octonav.storeys (building_id, position, number, floor_z) VALUES (1, 99, 99, 0)",
            "CREATE TABLE octonav.analyst_scratch (x int)",
            "SELECT * FROM octonav.api_keys",
        ):
            with pytest.raises(psycopg.errors.InsufficientPrivilege):
                conn.execute(statement)


def test_the_exterior_door_is_the_one_exit(building: Building) -> None:
    graph = load_graph(building.url, building.id)
    exits = building_exits(building.url, building.id, graph)
    assert len(exits) == 1 and exits.storey[0] == 0
    x, y, _ = building.result.frame.to_input(exits.xyz_m)[0]
    assert DOOR_X_M[0] - 0.3 < x < DOOR_X_M[1] + 0.3 and y < EXTERIOR_WALL_M + 1.0
    assert exits.width_m[0] == pytest.approx(DOOR_X_M[1] - DOOR_X_M[0], abs=0.3)


def test_indoorgml_of_the_building_is_schema_valid(building: Building) -> None:
    document = indoorgml_document(building.result.graph, building.result.frame.to_input, srs_name="input")
    xmlschema.XMLSchema(str(SCHEMA_PATH), allow="local").validate(document)
    root = etree.fromstring(document)
    ns = {"c": CORE_NS}
    assert len(root.findall(".//c:SpaceLayer", ns)) == 2
    assert len(root.findall(".//c:CellSpace", ns)) >= 3  # two floors and a flight at least
    assert root.findall(".//c:InterLayerConnection", ns)  # the storeys are linked through the stairs


def test_georeference_repository_keeps_the_record_per_organisation(building: Building) -> None:
    record = {"epsg": 28992, "scale": 1.0, "rotation_deg": 0.0, "translation": [1.0, 2.0, 3.0]}
    georef_repository.set_georeference(building.url, ORG, building.id, record)
    assert georef_repository.get_georeference(building.url, ORG, building.id) == record
    assert _rows(building.url, "SELECT srid FROM octonav.buildings WHERE id = %s", (building.id,)) == [
        (28992,)
    ]
    with pytest.raises(NotFound):
        georef_repository.get_georeference(building.url, "someone-else", building.id)
    with pytest.raises(NotFound):
        georef_repository.set_georeference(building.url, "someone-else", building.id, record)


def test_http_georeference_exits_and_indoorgml(building: Building) -> None:
    with running_server(building.url) as base_url, httpx.Client(base_url=base_url, timeout=60) as client:
        _http_checks(client, building)


def _http_checks(client: httpx.Client, building: Building) -> None:
    key = {"X-API-Key": key_repository.create_api_key(building.url, ORG)}
    other = {"X-API-Key": key_repository.create_api_key(building.url, "other-org")}
    base = f"/v1/buildings/{public_id(building.url, building.id)}"
    local = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [20.0, 12.0, 3.0], [0.0, 12.0, 3.0]])
    angle = math.radians(30.0)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    world = np.column_stack([local[:, :2] @ rot.T + [155000.0, 463000.0], local[:, 2] + 1.5])
    body = {
        "epsg": 28992,
        "control_points": [
            {"input": i.tolist(), "world": w.tolist()} for i, w in zip(local, world, strict=True)
        ],
    }
    assert client.post(f"{base}/georeference", json=body).status_code == 401
    assert client.post(f"{base}/georeference", json=body, headers=other).status_code == 404
    assert client.post(f"{base}/georeference", json={**body, "epsg": 4326}, headers=key).status_code == 422
    fit = client.post(f"{base}/georeference", json=body, headers=key)
    assert fit.status_code == 200, fit.text
    assert fit.json()["rotation_deg"] == pytest.approx(30.0) and fit.json()["rms_horizontal_m"] < 1e-6
    assert len(fit.json()["residuals"]) == 4

    # every GeoJSON output of the building is available in the world CRS once it is georeferenced
    def to_world_xy(xyz: np.ndarray) -> np.ndarray:
        return xyz[..., :2] @ rot.T + [155000.0, 463000.0]

    params = {"class": "wall", "limit": 5}
    leaves = client.get(f"{base}/leaves", params=params, headers=key).json()
    leaves_rd = client.get(f"{base}/leaves", params={**params, "crs": "EPSG:28992"}, headers=key).json()
    for plain, moved in zip(leaves["features"], leaves_rd["features"], strict=True):
        ring = np.array(plain["geometry"]["coordinates"][0])
        ring_rd = np.array(moved["geometry"]["coordinates"][0])
        np.testing.assert_allclose(ring_rd[:, :2], to_world_xy(ring), atol=2e-4)
        np.testing.assert_allclose(ring_rd[:, 2], ring[:, 2] + 1.5, atol=2e-4)
    graph = client.get(f"{base}/graph", params={"storey": 0}, headers=key).json()
    graph_rd = client.get(f"{base}/graph", params={"storey": 0, "crs": "EPSG:28992"}, headers=key)
    assert graph_rd.status_code == 200, graph_rd.text
    first = np.array(graph["features"][0]["geometry"]["coordinates"])
    moved_first = np.array(graph_rd.json()["features"][0]["geometry"]["coordinates"])
    np.testing.assert_allclose(moved_first[..., :2], to_world_xy(first), atol=2e-4)
    unreferenced = client.get(f"{base}/leaves", params={"crs": "EPSG:9999999"}, headers=key)
    assert unreferenced.status_code == 422
    roomy = [
        f["geometry"]["coordinates"]
        for f in graph["features"]
        if f["properties"]["element"] == "node" and f["properties"]["clearance_m"] >= 0.4
    ]
    ends = {"from": ",".join(map(str, roomy[0])), "to": ",".join(map(str, roomy[-1])), "profile": "person"}
    route = client.get(f"{base}/route", params=ends, headers=key)
    route_rd = client.get(f"{base}/route", params={**ends, "crs": "EPSG:28992"}, headers=key)
    assert route.status_code == route_rd.status_code == 200, route_rd.text
    line = np.array(route.json()["geometry"]["coordinates"])
    np.testing.assert_allclose(
        np.array(route_rd.json()["geometry"]["coordinates"])[:, :2], to_world_xy(line), atol=2e-4
    )
    assert route_rd.json()["properties"]["length_m"] == route.json()["properties"]["length_m"]

    local_exits = client.get(f"{base}/exits", headers=key).json()
    wgs84 = client.get(f"{base}/exits", params={"crs": "EPSG:4326"}, headers=key).json()
    assert len(local_exits["features"]) == len(wgs84["features"]) == 1
    lon, lat, _ = wgs84["features"][0]["geometry"]["coordinates"]
    assert lat == pytest.approx(52.1552, abs=3e-4) and lon == pytest.approx(
        5.3872, abs=5e-4
    )  # near RD origin
    assert client.get(f"{base}/exits", headers=other).status_code == 404

    xml = client.get(f"{base}/indoorgml", params={"crs": "EPSG:28992"}, headers=key)
    assert xml.status_code == 200 and xml.headers["content-type"].startswith("application/xml")
    xmlschema.XMLSchema(str(SCHEMA_PATH), allow="local").validate(xml.content)
    assert b"155" in xml.content  # world coordinates (RD eastings around 155 km)

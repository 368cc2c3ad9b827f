"""REST API over HTTP against the real database: health, auth, tenants, errors, buildings, leaves.

A uvicorn server runs in a thread on a free port; buildings are saved with the repository from the tiny
hand-built octree of ``conftest.py`` (3 full leaves), so every expected value can be worked out by hand.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import psycopg
import pytest
from api_support import Served, client, new_organisation, public_id, row_id, serving

from app.constants import LeafClass
from app.db.key_repository import create_api_key, revoke_api_key
from app.db.repository import save_building
from app.octree.types import Octree

pytestmark = pytest.mark.db

ORIGIN = (1000.0, 2000.0, 10.0)
ROTATION_DEG = 90.0


@pytest.fixture(scope="module")
def served(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serving(database_url, tmp_path_factory) as started:
        yield started


@pytest.fixture
def tenants(base_url: str, database_url: str) -> Iterator[tuple[httpx.Client, httpx.Client]]:
    """Clients of two fresh organisations A and B."""
    a = client(base_url, database_url, new_organisation("a"))
    b = client(base_url, database_url, new_organisation("b"))
    with a, b:
        yield a, b


def organisation_of(http: httpx.Client, database_url: str) -> str:
    with psycopg.connect(database_url) as connection:
        row = connection.execute(
            "SELECT organisation FROM octonav.api_keys WHERE prefix = %s", (http.headers["X-API-Key"][:12],)
        ).fetchone()
    assert row is not None
    return str(row[0])


def sha256_of(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def tiny_building(database_url: str, organisation: str, octree: Octree) -> str:
    """The tiny octree as a building rotated by 90 degrees at ORIGIN; leaves floor, wall, floor. Returns
    its public id."""
    building_id = save_building(
        database_url,
        name="tiny",
        organisation=organisation,
        source_sha256=sha256_of(organisation),
        point_count=9,
        origin_xyz=ORIGIN,
        rotation_deg=ROTATION_DEG,
        octree=octree,
        leaf_class=np.array([LeafClass.FLOOR, LeafClass.WALL, LeafClass.FLOOR]),
        leaf_storey=np.array([0, 0, -1]),
        summary={
            "storeys": [{"number": 0, "floor_z": 10.5, "ceiling_z": 12.0, "landing": False}],
            "stairs": [],
            "timings_s": {"read": 0.5},
            "octree": {"full_leaves": 3, "empty_leaves": 19},
        },
    )
    return public_id(database_url, building_id)


def test_health_and_readiness(base_url: str) -> None:
    assert httpx.get(f"{base_url}/healthz").json() == {"status": "ok"}
    ready = httpx.get(f"{base_url}/readyz")
    assert ready.status_code == 200 and ready.json()["status"] == "ready"


@pytest.mark.parametrize(
    "path",
    [
        "/v1/buildings",
        "/v1/buildings/1",
        f"/v1/buildings/bld_{'0' * 32}/leaves",
        f"/v1/jobs/job_{'0' * 32}",
        "/v1/buildings/1/route?from=0,0,0&to=1,1,1",
    ],
)
def test_requests_without_a_valid_key_are_401(base_url: str, path: str) -> None:
    for headers in ({}, {"X-API-Key": "onv_not-a-key"}, {"Authorization": "Bearer onv_not-a-key"}):
        response = httpx.get(base_url + path, headers=headers)
        assert response.status_code == 401, headers
        assert response.json()["error"]["code"] == "unauthorized"
    assert httpx.post(f"{base_url}/v1/buildings", files={"file": b"LASF"}).status_code == 401


def test_a_key_works_in_header_bearer_and_query_until_revoked(base_url: str, database_url: str) -> None:
    key = create_api_key(database_url, new_organisation("keys"))
    url = f"{base_url}/v1/buildings"
    assert httpx.get(url, headers={"X-API-Key": key}).status_code == 200
    assert httpx.get(url, headers={"Authorization": f"Bearer {key}"}).status_code == 200
    assert httpx.get(url, params={"api_key": key}).status_code == 200
    with psycopg.connect(database_url) as connection:
        stored = connection.execute(
            "SELECT key_sha256, prefix FROM octonav.api_keys WHERE prefix = %s", (key[:12],)
        ).fetchone()
    assert stored is not None and key not in stored[0]  # only the hash is stored
    revoke_api_key(database_url, key[:12])
    assert httpx.get(url, headers={"X-API-Key": key}).status_code == 401


def test_another_organisation_sees_404_for_every_building_endpoint(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree
) -> None:
    a, b = tenants
    building = tiny_building(database_url, organisation_of(a, database_url), tiny_octree)
    prefix = f"/v1/buildings/{building}"
    for path in (
        prefix,
        f"{prefix}/leaves",
        f"{prefix}/graph",
        f"{prefix}/labelled.laz",
        f"{prefix}/route?from=1000,2000,10.5&to=999,2001,10.5",
    ):
        response = b.get(path)
        assert response.status_code == 404, path
        assert response.json()["error"]["code"] == "not_found"
        assert building not in response.text  # the same answer as for an id that names nothing
    assert b.delete(prefix).status_code == 404
    assert b.get("/v1/buildings").json()["buildings"] == []
    assert a.get(prefix).status_code == 200  # B's delete did not touch it


def test_building_detail_reports_counts_frame_storeys_and_timings(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree
) -> None:
    a, _ = tenants
    building = tiny_building(database_url, organisation_of(a, database_url), tiny_octree)
    body = a.get(f"/v1/buildings/{building}").json()
    assert body["id"] == building and body["status"] == "ready" and body["latest_job"] is None
    assert body["counts"] == {
        "points": 9,
        "full_leaves": 3,
        "empty_leaves": 19,
        "storeys": 1,
        "stairs": 0,
        "graph_nodes": 0,
        "graph_edges": 0,
    }
    assert body["frame"]["origin"] == list(ORIGIN) and body["frame"]["rotation_deg"] == ROTATION_DEG
    assert body["storeys"][0]["floor_z"] == 10.5 and body["timings_s"] == {"read": 0.5}
    listed = a.get("/v1/buildings").json()
    assert [item["id"] for item in listed["buildings"]] == [building] and listed["next_cursor"] is None


def test_building_list_pages_with_a_cursor(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree
) -> None:
    a, _ = tenants
    organisation = organisation_of(a, database_url)
    ids = []
    for index in range(3):
        ids.append(
            save_building(
                database_url,
                name=f"b{index}",
                organisation=organisation,
                source_sha256=sha256_of(f"{organisation}-{index}"),
                point_count=9,
                origin_xyz=ORIGIN,
                rotation_deg=0.0,
                octree=tiny_octree,
            )
        )
    seen, cursor = [], None
    while True:
        page = a.get("/v1/buildings", params={"limit": 2, **({"cursor": cursor} if cursor else {})}).json()
        seen += [item["id"] for item in page["buildings"]]
        if (cursor := page["next_cursor"]) is None:
            break
    assert seen == [public_id(database_url, building_id) for building_id in sorted(ids)]


def expected_footprint(lo_local: tuple[float, float], size_m: float) -> np.ndarray:
    """Input-coordinate corners of a local square, rotated by ROTATION_DEG about the origin, then shifted."""
    angle = np.radians(ROTATION_DEG)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    x0, y0 = lo_local
    square = np.array([[x0, y0], [x0 + size_m, y0], [x0 + size_m, y0 + size_m], [x0, y0 + size_m]])
    return square @ rotation.T + np.array(ORIGIN[:2])


def test_leaves_are_geojson_in_input_coordinates_filtered_and_paginated(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree
) -> None:
    a, _ = tenants
    building = tiny_building(database_url, organisation_of(a, database_url), tiny_octree)
    path = f"/v1/buildings/{building}/leaves"
    codes, cursor = [], None
    while True:  # one leaf per page: keyset order (level, code)
        page = a.get(path, params={"limit": 1, **({"cursor": cursor} if cursor else {})}).json()
        codes += [f["properties"]["code"] for f in page["features"]]
        if (cursor := page["next_cursor"]) is None:
            break
    assert codes == [0, 7, 9]
    feature = a.get(path, params={"limit": 1}).json()["features"][0]
    ring = np.array(feature["geometry"]["coordinates"][0])
    assert ring.shape == (5, 3) and np.array_equal(ring[0], ring[-1])
    # leaf 0: local box x -1..-0.5, y 2..2.5, z 0.5..1 (tiny_octree's root cube at (-1, 2, 0.5))
    np.testing.assert_allclose(
        np.sort(ring[:4, :2], axis=0), np.sort(expected_footprint((-1, 2), 0.5), axis=0)
    )
    assert np.all(ring[:, 2] == 10.5) and feature["properties"]["z_max"] == 11.0
    assert feature["properties"]["class_name"] == "floor" and feature["properties"]["storey"] == 0

    def codes_of(**params: str | int) -> list[int]:
        response = a.get(path, params=params)
        assert response.status_code == 200, response.text
        return [f["properties"]["code"] for f in response.json()["features"]]

    assert codes_of(**{"class": "floor"}) == [0, 9] and codes_of(**{"class": "66"}) == [7]
    assert codes_of(storey=0) == [0, 7]
    # leaf 9 (local x 0.5..1, y 2..2.5) lies at input x 997.5..998, y 2000.5..2001
    assert codes_of(bbox="997.4,2000.4,998.1,2001.1") == [9]
    assert codes_of(bbox="997.4,2000.4,10,998.1,2001.1,10.4") == []  # below the leaf's z 10.5..11
    assert len(codes_of(occupied="false", limit=100)) == 19


@pytest.mark.parametrize(
    "params",
    [
        {"bbox": "1,2,3"},
        {"bbox": "a,b,c,d"},
        {"bbox": "1,2,nan,4"},
        {"class": "kitchen"},
        {"cursor": "not-a-cursor"},
        {"limit": 0},
        {"storey": "x"},
    ],
)
def test_bad_leaf_queries_are_422_with_a_reason(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree, params: dict
) -> None:
    a, _ = tenants
    building = tiny_building(database_url, organisation_of(a, database_url), tiny_octree)
    response = a.get(f"/v1/buildings/{building}/leaves", params=params)
    assert response.status_code == 422
    error = response.json()["error"]
    assert error["code"] in ("invalid_config", "validation_error") and error["message"]


def test_delete_removes_rows_and_files_and_unknown_ids_are_404(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree, data_dir: Path
) -> None:
    a, _ = tenants
    building = tiny_building(database_url, organisation_of(a, database_url), tiny_octree)
    outputs = data_dir / "buildings" / str(row_id(database_url, building))
    outputs.mkdir(parents=True)
    (outputs / "labelled.laz").write_bytes(b"LASF")
    assert a.get(f"/v1/buildings/{building}/labelled.laz").content == b"LASF"
    internal_id = row_id(database_url, building)
    assert a.delete(f"/v1/buildings/{building}").status_code == 204
    assert not outputs.exists()
    assert a.get(f"/v1/buildings/{building}").status_code == 404
    assert a.delete(f"/v1/buildings/{building}").status_code == 404
    with psycopg.connect(database_url) as connection:
        leaves = connection.execute(
            "SELECT count(*) FROM octonav.leaves WHERE building_id = %s", (internal_id,)
        ).fetchone()
    assert leaves == (0,)


def test_errors_have_one_shape(tenants: tuple[httpx.Client, httpx.Client]) -> None:
    a, _ = tenants
    for response, status, code in (
        (a.get("/v1/buildings/999999999"), 404, "not_found"),
        (a.get("/v1/jobs/999999999"), 404, "not_found"),
        (a.get("/v1/buildings/0"), 404, "not_found"),
        (a.get("/v1/buildings/99999999999999999999"), 404, "not_found"),
        (a.get("/v1/buildings/bld_%00"), 404, "not_found"),
        (a.get("/v1/nowhere"), 404, "not_found"),
        (a.put("/v1/buildings"), 405, "method_not_allowed"),
        (a.post("/v1/buildings/1/route", content=b"{"), 422, "validation_error"),
    ):
        assert response.status_code == status, response.text
        assert set(response.json()) == {"error"} and response.json()["error"]["code"] == code
        assert response.json()["error"]["message"]


def test_route_on_a_building_without_a_graph_is_404(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree
) -> None:
    a, _ = tenants
    building = tiny_building(database_url, organisation_of(a, database_url), tiny_octree)
    response = a.get(
        f"/v1/buildings/{building}/route", params={"from": "997.8,1999.2,10.5", "to": "997.8,2000.7,10.5"}
    )
    assert response.status_code == 404 and response.json()["error"]["code"] == "not_found"


def test_public_ids_are_random_and_an_unknown_id_of_any_form_is_the_same_404(
    tenants: tuple[httpx.Client, httpx.Client], database_url: str, tiny_octree: Octree
) -> None:
    a, b = tenants
    organisation = organisation_of(a, database_url)
    first = tiny_building(database_url, organisation, tiny_octree)
    second_row = save_building(
        database_url,
        name="second",
        organisation=organisation,
        source_sha256=sha256_of(organisation + "-second"),
        point_count=9,
        origin_xyz=ORIGIN,
        rotation_deg=0.0,
        octree=tiny_octree,
    )
    second = public_id(database_url, second_row)
    assert row_id(database_url, first) + 1 == second_row  # consecutive rows ...
    listed = [item["id"] for item in a.get("/v1/buildings").json()["buildings"]]
    assert listed == [first, second]
    for shown in listed:  # ... whose public ids are prefixed, of one length, random
        assert re.fullmatch(r"bld_[0-9a-f]{32}", shown), shown
    first_random, second_random = int(first[4:], 16), int(second[4:], 16)
    assert abs(first_random - second_random) > 2**64  # not one after the other
    assert bin(first_random ^ second_random).count("1") > 20  # most bits differ, not a counter's few

    def error_of(path: str) -> tuple[int, dict[str, object]]:
        response = b.get(path)
        return response.status_code, response.json()

    another_organisations = error_of(f"/v1/buildings/{first}")
    assert another_organisations[0] == 404
    for malformed in (str(second_row), "0", "-1", "9" * 30, "bld_xyz", first.upper(), first + "0", "job_1"):
        assert error_of(f"/v1/buildings/{malformed}") == another_organisations, malformed
        assert error_of(f"/v1/buildings/{malformed}/leaves") == another_organisations, malformed
    # the owner's own row id is no way in either
    assert a.get(f"/v1/buildings/{second_row}").json() == another_organisations[1]
    route = f"/v1/buildings/{second_row}/route?from=1000,2000,10.5&to=999,2001,10.5"
    assert a.get(route).status_code == 404

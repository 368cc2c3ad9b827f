"""What one organisation sends must not hurt another, and no input is a server error: over HTTP, against
the real database, with no worker (accepted jobs stay queued)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import psycopg
import pytest
from api_support import Served, client, new_organisation, public_id, row_id, save_tiny_building, serving
from hostile_files import cloud_xyz, write_cloud

pytestmark = pytest.mark.db


@pytest.fixture(scope="module")
def served(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serving(database_url, tmp_path_factory) as started:
        yield started


@pytest.fixture
def http(base_url: str, database_url: str) -> Iterator[httpx.Client]:
    with client(base_url, database_url, new_organisation("hardening")) as c:
        yield c


def job_source(database_url: str, job_id: str) -> Path:
    with psycopg.connect(database_url) as connection:
        row = connection.execute(
            "SELECT source_path FROM octonav.jobs WHERE public_id = %s", (job_id,)
        ).fetchone()
    assert row is not None
    return Path(row[0])


def stored_files(data_dir: Path) -> set[str]:
    folder = data_dir / "uploads"
    return {p.name for p in folder.iterdir()} if folder.is_dir() else set()


def test_a_failed_upload_never_removes_the_file_another_organisations_job_shares(
    http: httpx.Client, base_url: str, database_url: str, tmp_path: Path, data_dir: Path
) -> None:
    cloud = write_cloud(tmp_path / "shared.las", cloud_xyz(seed=21)).read_bytes()
    queued = http.post("/v1/buildings", files={"file": ("a.las", cloud)})
    assert queued.status_code == 202, queued.text
    shared = job_source(database_url, queued.json()["job_id"])
    assert shared.is_file()
    with client(base_url, database_url, new_organisation("other")) as other:
        bad_trajectory = cloud[:300]
        refused = other.post(
            "/v1/buildings", files={"file": ("b.las", cloud), "trajectory": ("t.las", bad_trajectory)}
        )
        assert refused.status_code == 422 and refused.json()["error"]["code"] == "invalid_trajectory"
        assert str(data_dir) not in refused.text and ".upload-" not in refused.text
        # every other check that fails after the cloud is received
        refused = other.post("/v1/buildings", files={"file": ("b.las", cloud[:-5])})
        assert refused.status_code == 422 and str(data_dir) not in refused.text
    assert shared.is_file() and shared.read_bytes() == cloud
    assert not any(name.startswith(".upload-") for name in stored_files(data_dir))


def test_deleting_a_building_removes_its_upload_only_when_nothing_else_refers_to_it(
    http: httpx.Client, base_url: str, database_url: str, tmp_path: Path
) -> None:
    cloud = write_cloud(tmp_path / "del.las", cloud_xyz(seed=22)).read_bytes()
    first = http.post("/v1/buildings", files={"file": ("a.las", cloud)}).json()["job_id"]
    path = job_source(database_url, first)
    with client(base_url, database_url, new_organisation("sharer")) as other:
        second = other.post("/v1/buildings", files={"file": ("b.las", cloud)}).json()["job_id"]
    assert job_source(database_url, second) == path
    # both jobs succeed (as a worker would record it), each for a building of its organisation
    with psycopg.connect(database_url) as connection:
        ids = []
        for job_id in (first, second):
            ids.append(
                connection.execute(
                    "INSERT INTO octonav.buildings (organisation, name, source_sha256, source_path, status, "
                    "point_count, origin_x, origin_y, origin_z, rotation_deg, leaf_size_m, depth) "
                    "SELECT organisation, name, source_sha256, source_path, 'ready', 1, 0, 0, 0, 0, 0.05, 9 "
                    "FROM octonav.jobs WHERE public_id = %s RETURNING public_id",
                    (job_id,),
                ).fetchone()[0]
            )
            connection.execute(
                "UPDATE octonav.jobs SET state = 'succeeded', building_id = "
                "(SELECT id FROM octonav.buildings WHERE public_id = %s) WHERE public_id = %s",
                (ids[-1], job_id),
            )
    assert http.delete(f"/v1/buildings/{ids[0]}").status_code == 204
    assert path.is_file()  # the other organisation's building still refers to it
    with client(base_url, database_url, new_organisation("x")) as stranger:
        assert stranger.delete(f"/v1/buildings/{ids[1]}").status_code == 404
    with psycopg.connect(database_url) as connection:
        owner = connection.execute(
            "SELECT organisation FROM octonav.buildings WHERE public_id = %s", (ids[1],)
        ).fetchone()[0]
    with client(base_url, database_url, owner) as sharer:
        assert sharer.delete(f"/v1/buildings/{ids[1]}").status_code == 204
    assert not path.exists()


def test_a_job_error_names_the_upload_not_the_server_path(
    http: httpx.Client, database_url: str, tmp_path: Path, data_dir: Path
) -> None:
    from app.worker import run_job

    cloud = write_cloud(tmp_path / "gone.las", cloud_xyz(seed=23)).read_bytes()
    job_id = http.post("/v1/buildings", files={"file": ("g.las", cloud)}).json()["job_id"]
    job_source(database_url, job_id).unlink()
    assert run_job(database_url, row_id(database_url, job_id)) == "failed"
    job = http.get(f"/v1/jobs/{job_id}").json()
    assert job["state"] == "failed" and "uploaded file" in job["error_message"]
    assert str(data_dir) not in json.dumps(job)


@pytest.fixture(scope="module")
def georeferenced(base_url: str, database_url: str, tiny_building_org: tuple[str, str]) -> tuple[str, str]:
    organisation, building_id = tiny_building_org
    points = [
        {"input": [10.0, 20.0, 0.0], "world": [155000.0, 463000.0, 1.0]},
        {"input": [20.0, 20.0, 0.0], "world": [155010.0, 463000.0, 1.0]},
        {"input": [10.0, 30.0, 0.0], "world": [155000.0, 463010.0, 1.0]},
    ]
    with client(base_url, database_url, organisation) as c:
        answer = c.post(
            f"/v1/buildings/{building_id}/georeference", json={"epsg": 28992, "control_points": points}
        )
        assert answer.status_code == 200, answer.text
    return organisation, building_id


@pytest.fixture(scope="module")
def tiny_building_org(database_url: str) -> tuple[str, str]:
    from conftest import make_tiny_octree

    organisation = new_organisation("odd")
    building_id = save_tiny_building(database_url, organisation, make_tiny_octree(), "1" * 64)
    return organisation, public_id(database_url, building_id)


@pytest.mark.parametrize(
    "data",
    [
        {"name": "hall\x00"},
        {"name": "line\nbreak"},
        {"leaf_size_m": "nan"},
        {"leaf_size_m": "1e999"},
        {"config": "[" * 100_000 + "]" * 100_000},
        {"config": '{"octree": {"leaf_size_m": NaN}}'},
        {"config": '{"octree": {"leaf_size_m": 1e999}}'},
        {"config": '{"octree": {"leaf_size_m": ' + "9" * 5000 + "}}"},
    ],
    ids=["nul", "newline", "nan", "inf", "deep", "nan-json", "inf-json", "long-int"],
)
def test_odd_upload_fields_are_422_and_leave_nothing_on_disk(
    http: httpx.Client, tmp_path: Path, data_dir: Path, data: dict[str, str]
) -> None:
    cloud = write_cloud(tmp_path / "odd.las", cloud_xyz(seed=31)).read_bytes()
    before = stored_files(data_dir)
    response = http.post("/v1/buildings", files={"file": ("o.las", cloud)}, data=data)
    assert response.status_code == 422, response.text
    assert response.json()["error"]["code"] == "invalid_config"
    assert stored_files(data_dir) == before


def test_a_file_name_with_control_characters_is_kept_readable(
    http: httpx.Client, tmp_path: Path, database_url: str
) -> None:
    cloud = write_cloud(tmp_path / "nul.las", cloud_xyz(seed=32)).read_bytes()
    # by hand: httpx would percent-encode the NUL of the file name
    body = (
        b'--b\r\nContent-Disposition: form-data; name="file"; filename="scan\x00.las"\r\n'
        b"Content-Type: application/octet-stream\r\n\r\n" + cloud + b"\r\n--b--\r\n"
    )
    response = http.post(
        "/v1/buildings", content=body, headers={"Content-Type": "multipart/form-data; boundary=b"}
    )
    assert response.status_code == 202, response.text
    job = http.get(response.json()["status_url"]).json()
    assert job["filename"] == "scan\ufffd.las"


@pytest.mark.parametrize("value", ["²", "٦٧", "6\x007", "9" * 30])
def test_odd_leaf_classes_are_422(
    base_url: str, database_url: str, tiny_building_org: tuple[str, str], value: str
) -> None:
    organisation, building_id = tiny_building_org
    with client(base_url, database_url, organisation) as c:
        assert c.get(f"/v1/buildings/{building_id}/leaves", params={"class": "66"}).status_code == 200
        response = c.get(f"/v1/buildings/{building_id}/leaves", params={"class": value})
    assert response.status_code == 422, response.text


@pytest.mark.parametrize(
    ("crs", "fragment"),
    [
        ("EPSG:²", "EPSG:4326"),
        ("EPSG:" + "9" * 20, "EPSG:4326"),
        ("EPSG:99999999", "unknown"),
        ("EPSG:4978", "geocentric"),
        ("EPSG:3855", "neither"),
        ("EPSG:4326\x00", "EPSG:4326"),
    ],
)
def test_odd_output_crs_are_422_on_every_endpoint(
    base_url: str, database_url: str, georeferenced: tuple[str, str], crs: str, fragment: str
) -> None:
    organisation, building_id = georeferenced
    with client(base_url, database_url, organisation) as c:
        for endpoint in ("leaves", "graph", "exits", "indoorgml"):
            response = c.get(f"/v1/buildings/{building_id}/{endpoint}", params={"crs": crs})
            assert response.status_code == 422, (endpoint, response.text)
            assert fragment in response.json()["error"]["message"], (endpoint, response.text)


def test_geographic_output_is_longitude_then_latitude(
    base_url: str, database_url: str, georeferenced: tuple[str, str]
) -> None:
    organisation, building_id = georeferenced
    with client(base_url, database_url, organisation) as c:
        for crs in ("EPSG:4326", "EPSG:4258", "EPSG:4979"):
            leaves = c.get(f"/v1/buildings/{building_id}/leaves", params={"crs": crs}).json()
            lon, lat = leaves["features"][0]["geometry"]["coordinates"][0][0][:2]
            assert 4.0 < lon < 7.0 and 51.0 < lat < 53.0, (crs, lon, lat)  # the Netherlands, x = longitude


@pytest.mark.parametrize("value", [1e300, -1e300, 1e10])
def test_control_points_out_of_range_are_422(
    base_url: str, database_url: str, tiny_building_org: tuple[str, str], value: float
) -> None:
    organisation, building_id = tiny_building_org
    points = [
        {"input": [0.0, 0.0, 0.0], "world": [value, 0.0, 0.0]},
        {"input": [10.0, 0.0, 0.0], "world": [0.0, value, 0.0]},
        {"input": [0.0, 10.0, 0.0], "world": [-value, -value, 0.0]},
    ]
    with client(base_url, database_url, organisation) as c:
        response = c.post(
            f"/v1/buildings/{building_id}/georeference", json={"epsg": 28992, "control_points": points}
        )
        assert response.status_code == 422, response.text
        nan = c.post(
            f"/v1/buildings/{building_id}/georeference",
            content='{"epsg": 28992, "control_points": [{"input": [NaN, 0, 0], "world": [0, 0, 0]}]}',
            headers={"Content-Type": "application/json"},
        )
        assert nan.status_code == 422, nan.text
        huge_epsg = c.post(
            f"/v1/buildings/{building_id}/georeference", json={"epsg": 10**30, "control_points": points}
        )
        assert huge_epsg.status_code == 422, huge_epsg.text


def test_keys_and_tokens_never_reach_the_access_log(base_url: str, database_url: str) -> None:
    import logging

    from app.db.key_repository import create_api_key

    key = create_api_key(database_url, new_organisation("logged"))
    lines: list[str] = []

    class Capture(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            lines.append(record.getMessage())

    access = logging.getLogger("uvicorn.access")
    handler, level = Capture(), access.level
    access.addHandler(handler)
    access.setLevel(logging.INFO)
    try:
        assert httpx.get(f"{base_url}/v1/buildings", params={"api_key": key}).status_code == 200
        httpx.get(f"{base_url}/v1/buildings/1/view", params={"token": "secret-token", "x": "1"})
    finally:
        access.removeHandler(handler)
        access.setLevel(level)
    assert len(lines) == 2, lines
    assert all(key not in line and "secret-token" not in line for line in lines), lines
    assert "api_key=[redacted]" in lines[0] and "token=[redacted]&x=1" in lines[1]


def test_a_header_claiming_fewer_points_than_the_file_holds_is_422(
    http: httpx.Client, tmp_path: Path
) -> None:
    import struct

    content = bytearray(write_cloud(tmp_path / "lying.las", cloud_xyz(3000, seed=41)).read_bytes())
    struct.pack_into("<I", content, 107, 10)  # LAS 1.2: legacy point count
    response = http.post("/v1/buildings", files={"file": ("lying.las", bytes(content))})
    assert response.status_code == 422, response.text
    assert "header claims 10 points but the file holds 3000" in response.json()["error"]["message"]


def test_a_cloud_without_a_storey_fails_its_job_with_the_reason(
    http: httpx.Client, database_url: str, tmp_path: Path
) -> None:
    from app.worker import run_job

    cloud = write_cloud(tmp_path / "sparse.las", cloud_xyz(seed=42)).read_bytes()
    job_id = http.post("/v1/buildings", files={"file": ("sparse.las", cloud)}).json()["job_id"]
    assert run_job(database_url, row_id(database_url, job_id)) == "failed"
    job = http.get(f"/v1/jobs/{job_id}").json()
    assert job["state"] == "failed" and job["error_code"] == "invalid_point_cloud", job
    assert "no storey found" in job["error_message"] and job["building_id"] is None

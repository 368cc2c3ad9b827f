"""POST /v1/buildings over HTTP: content-addressed storage, byte and point caps, validation by content,
queued jobs and their retry. No worker runs here, so accepted jobs stay queued."""

from __future__ import annotations

import hashlib
import json
import re
import socket
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import psycopg
import pytest
from api_support import Served, client, new_organisation, row_id, serving
from hostile_files import GENERATORS, cloud_xyz, huge_point_count, write_cloud

pytestmark = pytest.mark.db

MAX_UPLOAD_BYTES = 200_000
MAX_POINTS = 1500


@pytest.fixture(scope="module")
def served(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serving(
        database_url, tmp_path_factory, max_upload_bytes=MAX_UPLOAD_BYTES, max_points=MAX_POINTS
    ) as started:
        yield started


@pytest.fixture
def http(base_url: str, database_url: str) -> Iterator[httpx.Client]:
    with client(base_url, database_url, new_organisation("upload")) as c:
        yield c


def uploads(data_dir: Path) -> set[str]:
    folder = data_dir / "uploads"
    return {p.name for p in folder.iterdir()} if folder.is_dir() else set()


def job_row(database_url: str, job_id: str) -> dict:
    with psycopg.connect(database_url) as connection:
        cursor = connection.execute("SELECT * FROM octonav.jobs WHERE public_id = %s", (job_id,))
        names = [d.name for d in cursor.description or ()]
        row = cursor.fetchone()
    assert row is not None
    return dict(zip(names, row, strict=True))


def test_a_valid_upload_is_stored_by_hash_and_queued(
    http: httpx.Client, tmp_path: Path, data_dir: Path, database_url: str
) -> None:
    cloud = write_cloud(tmp_path / "cloud.las")
    trajectory = write_cloud(tmp_path / "walk.las", cloud_xyz(50, (10.0, 8.0, 0.0), seed=2))
    response = http.post(
        "/v1/buildings",
        files={
            "file": ("../../etc/passwd", cloud.read_bytes()),
            "trajectory": ("t.las", trajectory.read_bytes()),
        },
        data={"name": "hall", "leaf_size_m": "0.1", "config": json.dumps({"storeys": {}})},
    )
    assert response.status_code == 202, response.text
    job_id = response.json()["job_id"]
    assert response.headers["location"] == response.json()["status_url"] == f"/v1/jobs/{job_id}"
    assert re.fullmatch(r"job_[0-9a-f]{32}", job_id)
    sha256 = hashlib.sha256(cloud.read_bytes()).hexdigest()
    assert f"{sha256}.las" in uploads(data_dir)
    row = job_row(database_url, job_id)
    assert row["filename"] == "../../etc/passwd"  # verbatim, as metadata only
    assert row["source_path"] == str(data_dir / "uploads" / f"{sha256}.las")
    assert row["params"] == {"storeys": {}, "octree": {"leaf_size_m": 0.1}} and row["name"] == "hall"
    assert row["trajectory_path"].endswith(".las") and "walk" not in row["trajectory_path"]
    job = http.get(f"/v1/jobs/{job_id}").json()
    assert job["state"] == "queued" and job["filename"] == "../../etc/passwd" and job["building_id"] is None
    assert not any("passwd" in p.name for p in data_dir.rglob("*"))


def test_a_body_over_the_byte_cap_is_413_and_leaves_nothing(
    http: httpx.Client, tmp_path: Path, data_dir: Path
) -> None:
    before = uploads(data_dir)
    big = b"LASF" + bytes(MAX_UPLOAD_BYTES)
    response = http.post("/v1/buildings", files={"file": ("big.las", big)})
    assert response.status_code == 413 and response.json()["error"]["code"] == "payload_too_large"
    assert uploads(data_dir) == before


def _content_length(reply: bytes) -> int:
    """The Content-Length of a raw HTTP reply's headers (0 until they are complete or without one)."""
    head = reply.split(b"\r\n\r\n", 1)[0].decode(errors="replace").lower()
    values = [line.split(":", 1)[1] for line in head.split("\r\n") if line.startswith("content-length:")]
    return int(values[0]) if values else 0


def test_a_content_length_over_the_cap_is_refused_before_the_body(base_url: str, database_url: str) -> None:
    key = client(base_url, database_url, new_organisation("length")).headers["X-API-Key"]
    address = urlsplit(base_url)
    request = (
        f"POST /v1/buildings HTTP/1.1\r\nHost: {address.netloc}\r\nX-API-Key: {key}\r\n"
        f"Content-Type: multipart/form-data; boundary=x\r\nContent-Length: {10 * MAX_UPLOAD_BYTES}\r\n\r\n"
    )
    with socket.create_connection((address.hostname, address.port), timeout=10) as sock:
        sock.sendall(request.encode())  # no body is ever sent: the answer cannot come from counting bytes
        reply = b""
        # headers and body may arrive in separate segments: read until the body is complete
        while b"\r\n\r\n" not in reply or len(reply.split(b"\r\n\r\n", 1)[1]) < _content_length(reply):
            chunk = sock.recv(65536)
            if not chunk:
                break
            reply += chunk
    text = reply.decode(errors="replace")
    assert text.startswith("HTTP/1.1 413") and "payload_too_large" in text


def test_a_cloud_over_the_point_cap_is_413(http: httpx.Client, tmp_path: Path) -> None:
    cloud = write_cloud(tmp_path / "many.las", cloud_xyz(MAX_POINTS + 1))
    response = http.post("/v1/buildings", files={"file": ("many.las", cloud.read_bytes())})
    assert response.status_code == 413
    assert str(MAX_POINTS) in response.json()["error"]["message"]


@pytest.mark.parametrize("generator", GENERATORS, ids=lambda g: g.__name__)
def test_hostile_files_are_415_or_422_with_the_reason(
    generator, http: httpx.Client, tmp_path: Path, data_dir: Path
) -> None:
    hostile = generator(tmp_path)
    before = uploads(data_dir)
    content = hostile.path.read_bytes()
    response = http.post("/v1/buildings", files={"file": ("x.las", content)})
    error = response.json()["error"]
    if not content.startswith(b"LASF"):
        assert response.status_code == 415 and error["code"] == "unsupported_media_type"
    else:
        assert response.status_code == 422, response.text
        assert error["code"] == "invalid_point_cloud"
        if generator is not huge_point_count:  # the API checks its own point cap after the header rules
            assert hostile.expected in error["message"]
    assert str(data_dir) not in error["message"]  # the storage path stays private
    assert uploads(data_dir) == before


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"leaf_size_m": "-1"}, "leaf_size_m"),
        ({"leaf_size_m": "big"}, "leaf_size_m"),
        ({"config": "{"}, "JSON"),
        ({"config": "[1]"}, "object"),
        ({"config": '{"octree": {"colour": 1}}'}, "colour"),
        ({"config": '{"ingest": {"laz_time_limit_s": 1e9}}'}, "server"),
        ({"name": ""}, "name"),
        ({"leaf_size_m": "0.004"}, "leaf_size_m"),
        # every section is checked when the job is submitted, not first in the worker
        ({"config": '{"walls": {"min_column_cover": 1.5}}'}, "walls.min_column_cover"),
        ({"config": '{"normals": {"vertical_tolerance_deg": 120}}'}, "normals.vertical_tolerance_deg"),
        ({"config": '{"align": {"voxel_size_m": 0}}'}, "align.voxel_size_m"),
        ({"config": '{"graph": {"support_fraction": 2}}'}, "graph.support_fraction"),
    ],
)
def test_bad_parameters_are_422(http: httpx.Client, tmp_path: Path, data: dict, fragment: str) -> None:
    cloud = write_cloud(tmp_path / "cloud.las")
    response = http.post("/v1/buildings", files={"file": ("c.las", cloud.read_bytes())}, data=data)
    assert response.status_code == 422 and fragment in response.json()["error"]["message"]


def test_a_missing_file_or_a_bad_trajectory_is_422(http: httpx.Client, tmp_path: Path) -> None:
    assert http.post("/v1/buildings", data={"name": "x"}).status_code == 422
    cloud = write_cloud(tmp_path / "cloud.las")
    flat_box = write_cloud(tmp_path / "bad.las", cloud_xyz(20, (10.0, 8.0, 1.0), seed=3))
    (tmp_path / "bad.las").write_bytes(flat_box.read_bytes()[:300])
    response = http.post(
        "/v1/buildings",
        files={
            "file": ("c.las", cloud.read_bytes()),
            "trajectory": ("t.las", (tmp_path / "bad.las").read_bytes()),
        },
    )
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_trajectory"


def test_only_failed_jobs_can_be_retried(
    http: httpx.Client, tmp_path: Path, database_url: str, base_url: str
) -> None:
    cloud = write_cloud(tmp_path / "retry.las", cloud_xyz(seed=11))
    job_id = http.post("/v1/buildings", files={"file": ("r.las", cloud.read_bytes())}).json()["job_id"]
    conflict = http.post(f"/v1/jobs/{job_id}/retry")
    assert conflict.status_code == 409 and conflict.json()["error"]["code"] == "conflict"
    with psycopg.connect(database_url) as connection:
        connection.execute(
            "UPDATE octonav.jobs SET state = 'failed', error_code = 'internal_error', "
            "error_message = 'boom' WHERE public_id = %s",
            (job_id,),
        )
    failed = http.get(f"/v1/jobs/{job_id}").json()
    assert failed["state"] == "failed" and failed["error_message"] == "boom"
    retried = http.post(f"/v1/jobs/{job_id}/retry")
    assert retried.status_code == 202 and retried.json()["state"] == "queued"
    assert retried.json()["error_message"] is None
    with client(base_url, database_url, new_organisation("other")) as other:
        foreign = other.get(f"/v1/jobs/{job_id}")
        assert foreign.status_code == 404
        assert other.post(f"/v1/jobs/{job_id}/retry").json() == foreign.json()
        # a malformed id and the row id get the same answer as another organisation's job
        for wrong in (str(row_id(database_url, job_id)), "job_1", job_id.upper(), "job_%00"):
            assert other.get(f"/v1/jobs/{wrong}").json() == foreign.json(), wrong
            assert http.get(f"/v1/jobs/{wrong}").json() == foreign.json(), wrong


"""What one organisation sends must not hurt another, and no input is a server error: over HTTP, against
the real database, with no worker (accepted jobs stay queued)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import psycopg
import pytest
from api_support import Served, client, new_organisation, serving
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


def job_source(database_url: str, job_id: int) -> Path:
    with psycopg.connect(database_url) as connection:
        row = connection.execute("SELECT source_path FROM octonav.jobs WHERE id = %s", (job_id,)).fetchone()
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
                    "FROM octonav.jobs WHERE id = %s RETURNING id",
                    (job_id,),
                ).fetchone()[0]
            )
            connection.execute(
                "UPDATE octonav.jobs SET state = 'succeeded', building_id = %s WHERE id = %s",
                (ids[-1], job_id),
            )
    assert http.delete(f"/v1/buildings/{ids[0]}").status_code == 204
    assert path.is_file()  # the other organisation's building still refers to it
    with client(base_url, database_url, new_organisation("x")) as stranger:
        assert stranger.delete(f"/v1/buildings/{ids[1]}").status_code == 404
    with psycopg.connect(database_url) as connection:
        owner = connection.execute(
            "SELECT organisation FROM octonav.buildings WHERE id = %s", (ids[1],)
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
    assert run_job(database_url, job_id) == "failed"
    job = http.get(f"/v1/jobs/{job_id}").json()
    assert job["state"] == "failed" and "uploaded file" in job["error_message"]
    assert str(data_dir) not in json.dumps(job)

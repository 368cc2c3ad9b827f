"""The embedded cluster restarted under a running API and ``octonav worker``: the cluster keeps its port, the
API answers 503 during the outage and recovers without a restart, the worker reconnects and takes jobs.

Marked slow; skipped when ``$DATABASE_URL`` names another database (only the embedded cluster is ours
to stop).
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from api_support import Served, client, new_organisation, serving
from hostile_files import cloud_xyz, write_cloud
from jobs_support import running_worker
from sqlalchemy.engine import make_url

from app.db.embedded import ensure_cluster, stop_cluster

pytestmark = [
    pytest.mark.db,
    pytest.mark.slow,
    pytest.mark.skipif("DATABASE_URL" in os.environ, reason="restarts the embedded cluster only"),
]

RECOVERY_S = 20.0


@pytest.fixture(scope="module")
def served(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serving(database_url, tmp_path_factory) as started:
        yield started


@pytest.fixture(scope="module")
def worker(database_url: str, data_dir: Path) -> Iterator[subprocess.Popen[bytes]]:
    # the worker logs every job: to a file, so a full pipe can never stall it
    with running_worker(database_url, data_dir, data_dir / "worker.log") as process:
        yield process


def wait_for(condition, timeout_s: float, what: str) -> float:
    began = time.monotonic()
    while not condition():
        assert time.monotonic() - began < timeout_s, f"{what} after {timeout_s} s"
        time.sleep(0.2)
    return time.monotonic() - began


def test_a_restarted_cluster_keeps_its_port_and_the_service_recovers(
    base_url: str, database_url: str, data_dir: Path, worker: subprocess.Popen[bytes], tmp_path: Path
) -> None:
    with client(base_url, database_url, new_organisation("restart")) as http:
        assert http.get("/readyz").status_code == 200 and http.get("/v1/buildings").status_code == 200
        time.sleep(2)  # the worker is up and connected
        port = make_url(database_url).port
        assert stop_cluster()
        try:
            assert http.get("/readyz").status_code == 503
            outage = http.get("/v1/buildings")
            assert outage.status_code == 503 and outage.json()["error"]["code"] == "database_unavailable"
            time.sleep(3)  # TIME_WAIT sockets of the old server's connections linger on its port
        finally:
            restarted = ensure_cluster()
        assert make_url(restarted).port == port
        recovered = wait_for(lambda: http.get("/readyz").status_code == 200, RECOVERY_S, "/readyz still 503")
        assert http.get("/v1/buildings").status_code == 200
        # the worker came back too: a job queued now is taken and finished
        cloud = write_cloud(tmp_path / "after.las", cloud_xyz(seed=51)).read_bytes()
        status_url = http.post("/v1/buildings", files={"file": ("after.las", cloud)}).json()["status_url"]
        wait_for(
            lambda: http.get(status_url).json()["state"] == "failed",  # a random box holds no storey
            60 + RECOVERY_S,
            "the job was not taken after the restart",
        )
        assert "no storey" in http.get(status_url).json()["error_message"]
        assert worker.poll() is None, (data_dir / "worker.log").read_text()[-3000:]
    print(f"readyz recovered {recovered:.1f} s after the cluster was back on port {port}")

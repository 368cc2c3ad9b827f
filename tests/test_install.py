"""What the image installs, and nothing more: ``pip install -e '.[service]'`` (no dev extra) into a fresh
venv, then ``octonav serve`` and ``octonav worker`` from it, and upload -> job -> route over HTTP.

The venv is cached in the temporary directory under the hash of the checkout's path and ``pyproject.toml``
(built once per change of the dependencies, about a minute from the local package mirror). Marked slow.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from api_support import BUILDING_SPEC, free_port, new_organisation

from app.db.key_repository import create_api_key
from app.synth import generate, write_scan

pytestmark = [pytest.mark.db, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
JOB_TIMEOUT_S = 300


def service_venv() -> Path:
    """A venv with exactly ``.[service]`` installed, cached per checkout and ``pyproject.toml``."""
    # the install is editable: a venv cached for another checkout would run that checkout's code
    digest = hashlib.sha256(str(ROOT).encode() + (ROOT / "pyproject.toml").read_bytes()).hexdigest()[:16]
    venv = Path(tempfile.gettempdir()) / f"octonav-service-venv-{digest}"
    if (venv / ".complete").is_file():
        return venv
    shutil.rmtree(venv, ignore_errors=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run(
        [str(venv / "bin" / "pip"), "install", "-q", "-e", f"{ROOT}[service]"],
        check=True,
        capture_output=True,
        timeout=900,
    )
    (venv / ".complete").touch()
    return venv


@pytest.fixture(scope="module")
def venv() -> Path:
    return service_venv()


@pytest.fixture(scope="module")
def processes(venv: Path, database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    data_dir = tmp_path_factory.mktemp("install-data")
    port = free_port()
    env = {key: value for key, value in os.environ.items() if not key.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(OCTONAV_DATA_DIR=str(data_dir), PATH=f"{venv / 'bin'}:{env.get('PATH', '')}")
    octonav = str(venv / "bin" / "octonav")
    started = []
    with (data_dir / "serve.log").open("wb") as serve_log, (data_dir / "worker.log").open("wb") as worker_log:
        started.append(
            subprocess.Popen(
                [octonav, "serve", "--port", str(port), "--db", database_url], env=env, stderr=serve_log
            )
        )
        started.append(
            subprocess.Popen([octonav, "worker", "--db", database_url], env=env, stderr=worker_log)
        )
    base_url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"{base_url}/readyz", timeout=2).status_code == 200:
                break
        except httpx.TransportError:
            pass
        assert all(p.poll() is None for p in started), (data_dir / "serve.log").read_text()[-3000:]
        assert time.monotonic() < deadline, "octonav serve did not become ready"
        time.sleep(0.3)
    yield base_url
    for process in started:
        process.terminate()
    for process in started:
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()


def test_the_service_install_has_no_dev_packages(venv: Path) -> None:
    python = str(venv / "bin" / "python")
    assert subprocess.run([python, "-c", "import app.api.main, lxml, plotly"], check=False).returncode == 0
    for extra_only in ("pytest", "matplotlib", "trimesh"):  # dev, plot and sim extras
        found = subprocess.run([python, "-c", f"import {extra_only}"], check=False, capture_output=True)
        assert found.returncode != 0, f"{extra_only} is installed with .[service]"


def test_a_command_of_a_missing_extra_names_it_and_exits_2(venv: Path, tmp_path: Path) -> None:
    plotted = subprocess.run(
        [str(venv / "bin" / "octonav"), "plot", str(tmp_path)], check=False, capture_output=True, text=True
    )
    assert plotted.returncode == 2, plotted.stderr
    assert "pip install 'octonav[plot]'" in plotted.stderr and "Traceback" not in plotted.stderr


def test_upload_job_and_route_through_the_installed_commands(
    processes: str, database_url: str, tmp_path: Path
) -> None:
    scan = tmp_path / "scan.laz"
    write_scan(generate(BUILDING_SPEC), scan)
    key = create_api_key(database_url, new_organisation("install"))
    with httpx.Client(base_url=processes, headers={"X-API-Key": key}, timeout=60) as http:
        with scan.open("rb") as stream:
            accepted = http.post("/v1/buildings", files={"file": ("scan.laz", stream)})
        assert accepted.status_code == 202, accepted.text
        deadline = time.monotonic() + JOB_TIMEOUT_S
        while (job := http.get(accepted.json()["status_url"]).json())["state"] not in ("succeeded", "failed"):
            assert time.monotonic() < deadline, job
            time.sleep(0.5)
        assert job["state"] == "succeeded", job
        building = job["building_id"]
        nodes = [
            f
            for f in http.get(f"/v1/buildings/{building}/graph").json()["features"]
            if f["properties"]["element"] == "node" and f["properties"]["kind"] == "floor"
        ]
        by_storey = {}
        for node in sorted(nodes, key=lambda n: n["properties"]["clearance_m"]):
            by_storey[node["properties"]["storey"]] = node["geometry"]["coordinates"]
        low, high = by_storey[min(by_storey)], by_storey[max(by_storey)]
        route = http.get(
            f"/v1/buildings/{building}/route",
            params={"from": ",".join(map(str, low)), "to": ",".join(map(str, high))},
        )
        assert route.status_code == 200, route.text
        assert route.json()["properties"]["uses_stairs"]
        assert http.get(f"/v1/buildings/{building}/indoorgml").status_code == 200

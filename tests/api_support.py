"""Helpers of the API tests: a real uvicorn server on a free port with a private data directory, API keys.

No tests here; the API test modules import these (pytest collects nothing from this file).
"""

from __future__ import annotations

import socket
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import psycopg
import pytest
import uvicorn

from app.api.main import create_app
from app.api.slow_clients import uvicorn_options
from app.db.key_repository import create_api_key
from app.db.repository import save_building
from app.octree.types import Octree
from app.public_ids import BUILDING_PREFIX
from app.synth import SUITE

#: two storeys and a flight, rotated and far from the origin: input coordinates differ from the local frame
BUILDING_SPEC = SUITE["simple"].replace(rotation_deg=12.0, offset_m=(85000.0, 445000.0, 3.0))


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextmanager
def running_server(database_url: str, **create_kwargs: int) -> Iterator[str]:
    """Serve ``create_app(database_url, ...)`` with uvicorn in a thread; yield its base URL."""
    port = free_port()
    config = uvicorn.Config(
        create_app(database_url, **create_kwargs),
        host="127.0.0.1",
        port=port,
        log_level="warning",
        lifespan="on",
        **uvicorn_options(),  # the time limits of `octonav serve`
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


@dataclass(frozen=True)
class Served:
    """A running API server and the data directory it (and any worker started with it) uses."""

    base_url: str
    data_dir: Path


@contextmanager
def serving(
    database_url: str, tmp_path_factory: pytest.TempPathFactory, **create_kwargs: int
) -> Iterator[Served]:
    """A private ``$OCTONAV_DATA_DIR`` and a server on it, for one test module."""
    with pytest.MonkeyPatch.context() as patch:
        data_dir = tmp_path_factory.mktemp("octonav-data")
        patch.setenv("OCTONAV_DATA_DIR", str(data_dir))
        with running_server(database_url, **create_kwargs) as base_url:
            yield Served(base_url, data_dir)


def new_organisation(prefix: str) -> str:
    """A fresh organisation name, so tests sharing the session database never see each other's rows."""
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def client(base_url: str, database_url: str, organisation: str) -> httpx.Client:
    """An httpx client carrying a new API key of ``organisation``."""
    key = create_api_key(database_url, organisation, label="tests")
    return httpx.Client(base_url=base_url, headers={"X-API-Key": key}, timeout=60)


def public_id(database_url: str, building_id: int) -> str:
    """The public id (what the API shows) of the building of row id ``building_id``."""
    with psycopg.connect(database_url) as connection:
        row = connection.execute(
            "SELECT public_id FROM octonav.buildings WHERE id = %s", (building_id,)
        ).fetchone()
    assert row is not None
    return str(row[0])


def row_id(database_url: str, public: str) -> int:
    """The row id (internal: database rows, the data directory, the worker) of the building or job of a
    public id."""
    table = "buildings" if public.startswith(BUILDING_PREFIX) else "jobs"
    with psycopg.connect(database_url) as connection:
        row = connection.execute(f"SELECT id FROM octonav.{table} WHERE public_id = %s", (public,)).fetchone()
    assert row is not None
    return int(row[0])


def save_tiny_building(database_url: str, organisation: str, octree: Octree, source_sha256: str) -> int:
    """The tiny hand-built octree (three labelled leaves, turned 30°) stored for ``organisation``."""
    return save_building(
        database_url,
        name="tiny",
        organisation=organisation,
        source_sha256=source_sha256,
        point_count=9,
        origin_xyz=(10.0, 20.0, 0.0),
        rotation_deg=30.0,
        octree=octree,
        leaf_class=np.array([64, 66, 64]),
        leaf_storey=np.array([0, 0, -1]),
    )

"""Shared fixtures: a real PostGIS database (no mocks) and a tiny hand-built octree.

``database_url`` (session): ``$DATABASE_URL`` if set (its octonav tables are truncated by ``clean_db``);
otherwise a private database ``octonav_test_<pid>`` in the embedded cluster, so concurrent test sessions and
the ``octonav`` database of ``make demo`` never see each other's rows. Migrated to head either way.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import hypothesis_profiles  # noqa: F401  (registers the ``fast`` profile of ``make test-fast``)
import numpy as np
import psycopg
import pytest
from sqlalchemy.engine import make_url

from app.db.connection import engine_for
from app.db.embedded import ensure_cluster
from app.db.migrate import upgrade_head
from app.octree.types import EmptyLeaves, FullLeaves, Octree, OctreeFrame

TEST_DATABASE_PREFIX = "octonav_test_"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``db`` every test that reaches the database through ``database_url`` (also by way of
    ``clean_db`` or a fixture built on it) before ``-m "not db"`` selects: the edit loop needs none."""
    for item in items:
        if "database_url" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.db)


def _with_database(url: str, database: str) -> str:
    return make_url(url).set(database=database).render_as_string(hide_password=False)


def _drop_stale_test_databases(admin: psycopg.Connection[tuple[object, ...]]) -> None:
    """Drop test databases left by sessions that were killed (their pid is gone)."""
    names = admin.execute(
        "SELECT datname FROM pg_database WHERE datname LIKE %s", (TEST_DATABASE_PREFIX + "%",)
    ).fetchall()
    for (name,) in names:
        pid = int(str(name).removeprefix(TEST_DATABASE_PREFIX))
        if not os.path.exists(f"/proc/{pid}"):
            admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="session")
def database_url() -> Iterator[str]:
    """libpq URL of a migrated octonav database."""
    if explicit := os.environ.get("DATABASE_URL"):
        upgrade_head(explicit)
        yield explicit
        return
    cluster_url = ensure_cluster()
    name = f"{TEST_DATABASE_PREFIX}{os.getpid()}"
    with psycopg.connect(_with_database(cluster_url, "postgres"), autocommit=True) as admin:
        _drop_stale_test_databases(admin)
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{name}"')
    url = _with_database(cluster_url, name)
    upgrade_head(url)
    yield url
    engine_for(url).dispose()
    with psycopg.connect(_with_database(cluster_url, "postgres"), autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def clean_db(database_url: str) -> str:
    """``database_url`` with every octonav table emptied (identities restarted)."""
    with psycopg.connect(database_url, autocommit=True) as conn:
        tables = conn.execute(
            "SELECT string_agg(format('%I.%I', schemaname, tablename), ', ') "
            "FROM pg_tables WHERE schemaname = 'octonav'"
        ).fetchone()
        if tables and tables[0]:
            conn.execute(f"TRUNCATE {tables[0]} RESTART IDENTITY CASCADE")
    return database_url


@pytest.fixture
def tiny_octree() -> Octree:
    """:func:`make_tiny_octree`."""
    return make_tiny_octree()


def make_tiny_octree() -> Octree:
    """Depth-2 octree (4 x 4 x 4 cells of 0.5 m, root cube at (-1, 2, 0.5)) with 3 full leaves.

    Full leaves: codes 0 and 7 (octant 0 of level 1) and 9 (octant 1). Empty leaves: the other 6 octants at
    level 1 and the other 13 cells of octants 0 and 1 at level 2; together they tile the root cube.
    """
    full_codes = np.array([0, 7, 9], dtype=np.int64)
    ijk = np.array([[0, 0, 0], [1, 1, 1], [3, 0, 0]], dtype=np.int32)
    counts = np.array([3, 1, 5], dtype=np.int64)
    empty_codes = np.array(
        [2, 3, 4, 5, 6, 7] + [1, 2, 3, 4, 5, 6] + [8, 10, 11, 12, 13, 14, 15], dtype=np.int64
    )
    empty_levels = np.array([1] * 6 + [2] * 13, dtype=np.int8)
    frame = OctreeFrame(origin=np.array([-1.0, 2.0, 0.5]), leaf_size_m=0.5, depth=2)
    full = FullLeaves(
        codes=full_codes, ijk=ijk, counts=counts, sum_xyz=np.zeros((3, 3)), sum_outer=np.zeros((3, 6))
    )
    empty = EmptyLeaves(codes=empty_codes, levels=empty_levels)
    return Octree(frame=frame, full=full, empty=empty, point_leaf=np.array([0, 0, 0, 1, 2, 2, 2, 2, 2]))


# The API test modules each start their own server as a module-scoped ``served`` fixture (a
# ``tests.api_support.Served``); these two read it.
@pytest.fixture(scope="module")
def base_url(served: Any) -> str:
    """Base URL of the module's API server."""
    return str(served.base_url)


@pytest.fixture(scope="module")
def data_dir(served: Any) -> Path:
    """``$OCTONAV_DATA_DIR`` of the module's API server."""
    return Path(served.data_dir)

"""The embedded PostgreSQL + PostGIS default, URL precedence and migrations (real server, no mocks)."""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import psycopg
import pytest
from sqlalchemy import create_engine, inspect

from app.db import embedded, pg_binaries, settings
from app.db.migrate import current_revision, head_revision, upgrade_head
from app.db.settings import psycopg_url, sqlalchemy_url
from app.db.tables import SCHEMA, metadata
from app.errors import DatabaseUnavailable

needs_embedded = pytest.mark.skipif(bool(os.environ.get("DATABASE_URL")), reason="DATABASE_URL overrides it")


@pytest.fixture
def private_data_dir(tmp_path: Path) -> Iterator[Path]:
    """A data dir of its own, reachable by the postgres user when running as root."""
    parent = (
        Path(tempfile.mkdtemp(prefix="octonav-test-pg-", dir="/var/tmp")) if os.geteuid() == 0 else tmp_path
    )
    os.chmod(parent, 0o755)
    yield parent / "pgdata"
    embedded.stop_cluster(parent / "pgdata")
    shutil.rmtree(parent, ignore_errors=True)


@pytest.mark.db
@needs_embedded
def test_ensure_cluster_reuses_the_running_cluster() -> None:
    first = embedded.ensure_cluster()
    assert embedded.ensure_cluster() == first
    assert embedded.cluster_url() == first
    with psycopg.connect(first) as conn:
        row = conn.execute("SELECT current_database(), postgis_lib_version()").fetchone()
    assert row is not None and row[0] == embedded.DATABASE_NAME and row[1].startswith("3.")
    state = (embedded.data_dir() / "octonav.json").read_text()
    assert f'"port": {make_port(first)}' in state


def make_port(url: str) -> int:
    return int(url.rsplit(":", 1)[1].split("/")[0])


@pytest.mark.db
@pytest.mark.slow
def test_crashed_cluster_with_stale_pid_is_restarted(private_data_dir: Path) -> None:
    url = embedded.ensure_cluster(private_data_dir)
    pid = int((private_data_dir / "cluster" / "postmaster.pid").read_text().split()[0])
    os.kill(pid, signal.SIGKILL)  # a crash: postmaster.pid stays behind
    for _ in range(100):  # the postmaster is gone once it left /proc or became a zombie
        status = Path(f"/proc/{pid}/status")
        if not status.exists() or "zombie" in status.read_text():
            break
        time.sleep(0.05)
    assert (private_data_dir / "cluster" / "postmaster.pid").exists()
    restarted = embedded.ensure_cluster(private_data_dir)
    with psycopg.connect(restarted) as conn:
        assert conn.execute("SELECT 1").fetchone() == (1,)
    assert embedded.stop_cluster(private_data_dir) is True
    assert embedded.cluster_url(private_data_dir) is None
    assert make_port(restarted) > 0 and url.rsplit("@", 1)[0] == restarted.rsplit("@", 1)[0]


def test_missing_server_binaries_name_the_debian_package(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(pg_binaries, "PG_LIB_DIR", tmp_path)
    monkeypatch.setenv(pg_binaries.BINDIR_ENV, str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(DatabaseUnavailable, match="postgresql-15-postgis-3"):
        pg_binaries.find_bindir()


def test_explicit_url_wins_over_environment_and_embedded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(settings, "ensure_cluster", lambda: "postgresql://embedded/octonav")
    monkeypatch.setenv("DATABASE_URL", "postgres://env/octonav")
    assert settings.database_url("postgresql+psycopg://explicit/db") == "postgresql://explicit/db"
    assert settings.database_url() == "postgresql://env/octonav"
    monkeypatch.delenv("DATABASE_URL")
    assert settings.database_url() == "postgresql://embedded/octonav"


@pytest.mark.parametrize(
    "given", ["postgresql://u:p@h:5/d", "postgres://u:p@h:5/d", "postgresql+psycopg://u:p@h:5/d"]
)
def test_url_spellings_convert_for_both_drivers(given: str) -> None:
    assert psycopg_url(given) == "postgresql://u:p@h:5/d"
    assert sqlalchemy_url(given) == "postgresql+psycopg://u:p@h:5/d"


@pytest.mark.db
@pytest.mark.filterwarnings("ignore:Did not recognize type 'geometry'")
def test_migrations_are_at_head_and_match_the_core_tables(database_url: str) -> None:
    assert current_revision(database_url) == head_revision()
    engine = create_engine(sqlalchemy_url(database_url))
    try:
        inspector = inspect(engine)
        for table in metadata.sorted_tables:
            in_db = {column["name"] for column in inspector.get_columns(table.name, schema=SCHEMA)}
            assert in_db == {column.name for column in table.columns}, table.name
        indexes = {index["name"] for index in inspector.get_indexes("leaves", schema=SCHEMA)}
        assert "leaves_geom_idx" in indexes
    finally:
        engine.dispose()


@pytest.mark.db
def test_upgrade_head_is_idempotent(database_url: str) -> None:
    assert upgrade_head(database_url) == head_revision()
    assert current_revision(database_url) == head_revision()

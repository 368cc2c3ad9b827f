"""Migrations: each revision installs on an empty database and upgrades to head; released SQL is frozen."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import psycopg
import pytest
from alembic import command
from alembic.script import ScriptDirectory
from sqlalchemy.engine import make_url

from app.db.embedded import ensure_cluster
from app.db.migrate import MIGRATIONS_DIR, alembic_config, current_revision, head_revision

pytestmark = pytest.mark.db

#: sha256 of every released revision's own SQL; a change to a view or function is a new revision
FROZEN_SQL = {
    "0001/10_functions.sql": "82589855c37cf3210c69ff9b5720c587302c75a2a5148832eea7adcc87685451",
    "0001/20_views.sql": "7f15a4b2b0358febf58131d59b7a2c399e79f5d40004e8da05ea1685b6044ec3",
    "0004/10_functions.sql": "1208606c9a3f4ed16e3253c1f7511442380695bce2121a87ea076a350323ea1e",
    "0004/20_views.sql": "f2ffdbe428cc955483951aeeae6eff9a9c71ea37f8d2bbb3e6bc6f9034476d27",
    "0006/10_frames.sql": "863314c66b542f0ab941bd3422a4f3e0ebddc3fadab525a8937d7895fdd5ff86",
    "0004/30_role.sql": "5f6e1a7f9ebb9ffd456f00849854257abaddd24e3c87356cb226a7cfa7e04073",
}


def _revisions() -> list[str]:
    script = ScriptDirectory.from_config(alembic_config("postgresql://unused"))
    return [rev.revision for rev in reversed(list(script.walk_revisions()))]


def test_released_sql_is_unchanged() -> None:
    found = {
        str(path.relative_to(MIGRATIONS_DIR / "sql")): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted((MIGRATIONS_DIR / "sql").glob("*/*.sql"))
    }
    assert found == FROZEN_SQL, "a released revision's SQL changed: put the change in a new revision"


@pytest.mark.parametrize("revision", _revisions())
def test_a_fresh_install_at_each_revision_upgrades_to_head(revision: str) -> None:
    cluster = ensure_cluster()
    name = f"octonav_migration_{os.getpid()}_{revision}"
    admin_url = make_url(cluster).set(database="postgres").render_as_string(hide_password=False)
    url = make_url(cluster).set(database=name).render_as_string(hide_password=False)
    with psycopg.connect(admin_url, autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{name}"')
    try:
        command.upgrade(alembic_config(url), revision)
        assert current_revision(url) == revision
        command.upgrade(alembic_config(url), "head")
        assert current_revision(url) == head_revision()
        with psycopg.connect(url) as conn:
            views = {r[0] for r in conn.execute(
                "SELECT table_name FROM information_schema.views WHERE table_schema = 'octonav'"
            )}
        assert {"full_leaves", "building_counts", "leaf_class_names"} <= views
    finally:
        with psycopg.connect(admin_url, autocommit=True) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def test_migrations_read_no_sql_outside_their_revision() -> None:
    for source in sorted((MIGRATIONS_DIR / "versions").glob("*.py")):
        text = source.read_text()
        assert 'parents[2] / "sql"' not in text, f"{source.name} reads the project's current SQL"
    assert not (Path(MIGRATIONS_DIR).parent / "sql").exists()

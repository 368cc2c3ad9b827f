"""Migrations at start-up: ``upgrade_head(url)`` runs ``alembic upgrade head`` programmatically."""

from __future__ import annotations

import sys
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import create_engine, pool
from sqlalchemy.exc import OperationalError

from app.db.settings import database_url, psycopg_url, sqlalchemy_url
from app.errors import DatabaseUnavailable

PROJECT_DIR = Path(__file__).resolve().parents[2]
MIGRATIONS_DIR = PROJECT_DIR / "migrations"


def alembic_config(url: str) -> Config:
    """An Alembic config for ``url`` that leaves the caller's logging set-up alone."""
    if not (MIGRATIONS_DIR / "env.py").is_file():
        raise DatabaseUnavailable(
            f"migrations not found in {MIGRATIONS_DIR}; run octonav from its source tree"
        )
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    # ConfigParser interpolation: a literal % in a password must be doubled
    config.set_main_option("sqlalchemy.url", psycopg_url(url).replace("%", "%%"))
    return config


def head_revision() -> str:
    """The newest revision in ``migrations/versions``."""
    head = ScriptDirectory.from_config(alembic_config("postgresql://unused")).get_current_head()
    assert head is not None, "migrations/versions is empty"
    return head


def current_revision(url: str) -> str | None:
    """The revision the database is at (None before the first migration)."""
    engine = create_engine(sqlalchemy_url(url), poolclass=pool.NullPool)
    try:
        with engine.connect() as connection:
            return MigrationContext.configure(connection).get_current_revision()
    finally:
        engine.dispose()


def upgrade_head(url: str) -> str:
    """Bring the database at ``url`` to the newest schema; return the head revision.

    Raises
    ------
    DatabaseUnavailable
        If the database cannot be reached.
    """
    try:
        command.upgrade(alembic_config(url), "head")
    except OperationalError as exc:
        raise DatabaseUnavailable(f"could not reach the database to migrate it: {exc.orig}") from exc
    return head_revision()


def main() -> int:
    """``python -m app.db.migrate``: migrate ``$DATABASE_URL`` or the embedded cluster to head."""
    try:
        print(f"database at revision {upgrade_head(database_url())}")
    except DatabaseUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

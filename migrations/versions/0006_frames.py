"""Analysts' views in one frame: every geometry in input coordinates and, once georeferenced, in the world
CRS.

Runs its own frozen ``migrations/sql/0006/*.sql``: the functions ``octonav.local_to_input`` and
``octonav.input_to_world``; ``v_leaves_labelled`` and ``v_stairs`` gain ``*_input`` / ``*_world`` columns at
the end, and ``v_graph_nodes`` / ``v_graph_edges`` are new. The downgrade restores 0004's views.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-22
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

SQL_DIR = Path(__file__).resolve().parents[1] / "sql" / revision
PREVIOUS_VIEWS = Path(__file__).resolve().parents[1] / "sql" / "0004" / "20_views.sql"

DOWNGRADE = """
DROP VIEW IF EXISTS octonav.v_graph_edges, octonav.v_graph_nodes, octonav.v_leaves_labelled, octonav.v_stairs;
DROP FUNCTION IF EXISTS octonav.input_to_world(geometry, jsonb, integer);
DROP FUNCTION IF EXISTS octonav.local_to_input(geometry, float8, float8, float8, float8);
"""


def _run_script(sql: str) -> None:
    """Run a multi-statement script on the migration's connection (see 0001)."""
    dbapi_connection = op.get_bind().connection.dbapi_connection
    assert dbapi_connection is not None
    with dbapi_connection.cursor() as cursor:
        cursor.execute(sql)


def upgrade() -> None:
    for path in sorted(SQL_DIR.glob("*.sql")):
        _run_script(path.read_text())


def downgrade() -> None:
    _run_script(DOWNGRADE)
    _run_script(PREVIOUS_VIEWS.read_text())

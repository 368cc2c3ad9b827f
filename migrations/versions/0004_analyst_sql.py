"""Analysts' SQL: v_* views, Morton code functions, the read-only role octonav_analyst; georeference column.

Runs its own frozen scripts, ``migrations/sql/0004/*.sql`` in name order (they read the graph tables of 0002,
so they could not be part of 0001). A later change to a view or function is a new revision with its own SQL.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-13
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

SQL_DIR = Path(__file__).resolve().parents[1] / "sql" / revision

GEOREFERENCE_DDL = """
COMMENT ON COLUMN octonav.buildings.georeference IS
    'Similarity transform input -> world CRS fitted to control points (app.georef): epsg, scale, '
    'rotation_deg, translation, control_points, residuals, rms_horizontal_m; NULL when not georeferenced.';
COMMENT ON COLUMN octonav.buildings.srid IS
    'EPSG code of the world CRS: that of the georeference when set, else of the input coordinates; '
    'NULL when unknown.';
"""

DROP_ANALYST_SQL = """
DROP VIEW IF EXISTS octonav.v_leaves_labelled, octonav.v_walkable_area_per_storey, octonav.v_stairs,
    octonav.v_storeys;
DROP FUNCTION IF EXISTS octonav.encode_code(integer, integer, integer, integer),
    octonav.code_path(bigint, integer), octonav.code_ancestor(bigint, integer, integer),
    octonav.raster_nonzero_cells(bytea);
DO $$
BEGIN
    IF EXISTS (SELECT FROM pg_roles WHERE rolname = 'octonav_analyst') THEN
        ALTER DEFAULT PRIVILEGES IN SCHEMA octonav REVOKE SELECT ON TABLES FROM octonav_analyst;
        REVOKE ALL ON ALL TABLES IN SCHEMA octonav FROM octonav_analyst;
        REVOKE ALL ON ALL FUNCTIONS IN SCHEMA octonav FROM octonav_analyst;
        REVOKE ALL ON SCHEMA octonav FROM octonav_analyst;
    END IF;
END;
$$;
"""


def _run_script(sql: str) -> None:
    """Run a multi-statement script on the migration's connection (see 0001)."""
    dbapi_connection = op.get_bind().connection.dbapi_connection
    assert dbapi_connection is not None
    with dbapi_connection.cursor() as cursor:
        cursor.execute(sql)


def analyst_scripts() -> list[Path]:
    """The SQL files this migration runs, in order."""
    return sorted(SQL_DIR.glob("*.sql"))


def upgrade() -> None:
    _run_script(GEOREFERENCE_DDL)
    for path in analyst_scripts():
        _run_script(path.read_text())


def downgrade() -> None:
    # the role is cluster-wide (other databases may grant to it), so it is left in place
    _run_script(DROP_ANALYST_SQL)

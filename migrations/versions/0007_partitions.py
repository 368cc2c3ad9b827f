"""Per-building partitions for the whole save: leaves_<id> split by occupied, graph_nodes and graph_edges
partitioned by building; the occupied leaves' GiST and the graph's n-D GiST indexes dropped.

Runs its own frozen ``migrations/sql/0007/*.sql`` in name order: ``10_leaves.sql`` (occupied joins the
leaves' primary key, the partial GiST goes), ``20_graph.sql`` (the graph tables become partitioned, their rows
move into one partition per building, the delete trigger drops a building's partitions) and ``30_views.sql``
(the graph views again, on the new tables). The downgrade puts 0006's tables, indexes and views back, rows
included.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-23
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

SQL_DIR = Path(__file__).resolve().parents[1] / "sql" / revision

DOWNGRADE = """
DROP VIEW octonav.v_graph_edges, octonav.v_graph_nodes, octonav.v_walkable_area_per_storey;

ALTER TABLE octonav.graph_nodes RENAME TO graph_nodes_0007;
ALTER TABLE octonav.graph_nodes_0007 RENAME CONSTRAINT graph_nodes_pkey TO graph_nodes_0007_pkey;
ALTER TABLE octonav.graph_edges RENAME TO graph_edges_0007;
ALTER TABLE octonav.graph_edges_0007 RENAME CONSTRAINT graph_edges_pkey TO graph_edges_0007_pkey;
-- the columns, NOT NULLs and CHECKs of the partitioned tables, which 20_graph.sql made as 0002 had them
CREATE TABLE octonav.graph_nodes (LIKE octonav.graph_nodes_0007 INCLUDING DEFAULTS INCLUDING CONSTRAINTS,
    CONSTRAINT graph_nodes_pkey PRIMARY KEY (building_id, id));
CREATE INDEX graph_nodes_geom_idx ON octonav.graph_nodes USING gist (geom gist_geometry_ops_nd);
COMMENT ON TABLE octonav.graph_nodes IS
    'Navigation graph nodes in the local octree frame [m]: footprint centre at the walking surface. '
    'An actor may use a node when width/2 <= clearance_m and height <= headroom_m.';
COMMENT ON COLUMN octonav.graph_nodes.size_m IS 'Edge of the square footprint (floor: octree cut leaf).';
COMMENT ON COLUMN octonav.graph_nodes.layer IS
    'Index of the walking surface (storey floor, flight, landing) in graph_layers.';
CREATE TABLE octonav.graph_edges (LIKE octonav.graph_edges_0007 INCLUDING DEFAULTS INCLUDING CONSTRAINTS,
    CONSTRAINT graph_edges_pkey PRIMARY KEY (building_id, src, dst));
CREATE INDEX graph_edges_geom_idx ON octonav.graph_edges USING gist (geom gist_geometry_ops_nd);
COMMENT ON TABLE octonav.graph_edges IS
    'Undirected edges (src < dst) between graph_nodes of one building; step_m is |dz| of the ends.';
INSERT INTO octonav.graph_nodes SELECT * FROM octonav.graph_nodes_0007;
INSERT INTO octonav.graph_edges SELECT * FROM octonav.graph_edges_0007;
DROP TABLE octonav.graph_nodes_0007, octonav.graph_edges_0007;
CREATE OR REPLACE FUNCTION octonav.delete_graph() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    DELETE FROM octonav.graph_edges WHERE building_id = OLD.id;
    DELETE FROM octonav.graph_nodes WHERE building_id = OLD.id;
    RETURN OLD;
END;
$$;

-- each building's split leaves partition becomes one table again, attached once the key is 0006's
CREATE TEMP TABLE leaves_0007_split (name text, building bigint) ON COMMIT DROP;
DO $$
DECLARE
    part record;
BEGIN
    FOR part IN
        SELECT c.relname AS name, substr(c.relname, length('leaves_') + 1)::bigint AS building
        FROM pg_inherits AS i JOIN pg_class AS c ON c.oid = i.inhrelid
        WHERE i.inhparent = 'octonav.leaves'::regclass AND c.relkind = 'p'
    LOOP
        EXECUTE format('ALTER TABLE octonav.leaves DETACH PARTITION octonav.%I', part.name);
        EXECUTE format('ALTER TABLE octonav.%I RENAME TO %I', part.name, part.name || '_0007');
        EXECUTE format('CREATE TABLE octonav.%I (LIKE octonav.leaves INCLUDING DEFAULTS)', part.name);
        EXECUTE format('INSERT INTO octonav.%I SELECT * FROM octonav.%I', part.name, part.name || '_0007');
        EXECUTE format('DROP TABLE octonav.%I', part.name || '_0007');
        INSERT INTO leaves_0007_split VALUES (part.name, part.building);
    END LOOP;
END;
$$;
ALTER TABLE octonav.leaves DROP CONSTRAINT leaves_pkey;
ALTER TABLE octonav.leaves ADD CONSTRAINT leaves_pkey PRIMARY KEY (building_id, level, code);
CREATE INDEX leaves_geom_gist ON octonav.leaves USING gist (geom) WHERE occupied;
DO $$
DECLARE
    part record;
BEGIN
    FOR part IN SELECT * FROM leaves_0007_split LOOP
        EXECUTE format('ALTER TABLE octonav.leaves ATTACH PARTITION octonav.%I FOR VALUES IN (%s)',
                       part.name, part.building);
    END LOOP;
END;
$$;
COMMENT ON COLUMN octonav.leaves.geom IS
    'The leaf box''s min->max corner diagonal in the local frame (SRID 0). '
    'Its 3-D bounding box IS the leaf box, '
    'so "geom &&& ST_3DMakeBox(a, b)" (3-D BRIN index) finds exactly the leaves touching a box '
    '(bounding boxes are float4, rounded outwards). A two-point line is fixed-width EWKB, which lets '
    'octonav bulk-load leaves with binary COPY; use Box3D(geom) or octonav.leaf_solid() for the solid.';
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
    # the views of 0004 and 0006, the same text as this revision's (they read the restored tables)
    _run_script((SQL_DIR / "30_views.sql").read_text())

"""Navigation graph: graph_nodes (PointZ) and graph_edges (LineStringZ) with GiST indexes, graph_layers.

Revision ID: 0002
Revises: 0001
Create Date: 2024-06-15
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

GRAPH_DDL = """
-- graph_nodes and graph_edges carry no foreign key: its per-row check halved the COPY rate (measured:
-- 100 k edges 4.9 s -> 2.5 s). A trigger on buildings deletes a building's graph instead.
CREATE TABLE octonav.graph_nodes (
    building_id bigint NOT NULL,
    id          integer NOT NULL,
    geom        geometry(PointZ, 0) NOT NULL,
    storey      smallint NOT NULL,
    kind        text NOT NULL CHECK (kind IN ('floor', 'stair')),
    clearance_m real NOT NULL,
    headroom_m  real NOT NULL,
    size_m      real NOT NULL,
    layer       smallint NOT NULL,
    CONSTRAINT graph_nodes_pkey PRIMARY KEY (building_id, id)
);
CREATE INDEX graph_nodes_geom_idx ON octonav.graph_nodes USING gist (geom gist_geometry_ops_nd);
COMMENT ON TABLE octonav.graph_nodes IS
    'Navigation graph nodes in the local octree frame [m]: footprint centre at the walking surface. '
    'An actor may use a node when width/2 <= clearance_m and height <= headroom_m.';
COMMENT ON COLUMN octonav.graph_nodes.size_m IS 'Edge of the square footprint (floor: octree cut leaf).';
COMMENT ON COLUMN octonav.graph_nodes.layer IS
    'Index of the walking surface (storey floor, flight, landing) in graph_layers.';

CREATE TABLE octonav.graph_edges (
    building_id bigint NOT NULL,
    src         integer NOT NULL,
    dst         integer NOT NULL,
    geom        geometry(LineStringZ, 0) NOT NULL,
    length_m    real NOT NULL,
    kind        text NOT NULL CHECK (kind IN ('floor', 'stair', 'transition')),
    step_m      real NOT NULL,
    clearance_m real NOT NULL,
    headroom_m  real NOT NULL,
    CONSTRAINT graph_edges_pkey PRIMARY KEY (building_id, src, dst),
    CONSTRAINT graph_edges_order CHECK (src < dst)
);
CREATE INDEX graph_edges_geom_idx ON octonav.graph_edges USING gist (geom gist_geometry_ops_nd);
COMMENT ON TABLE octonav.graph_edges IS
    'Undirected edges (src < dst) between graph_nodes of one building; step_m is |dz| of the ends.';

CREATE TABLE octonav.graph_layers (
    building_id bigint NOT NULL REFERENCES octonav.buildings (id) ON DELETE CASCADE,
    layer       smallint NOT NULL,
    storey      smallint NOT NULL,
    kind        text NOT NULL CHECK (kind IN ('floor', 'stair')),
    origin_x    double precision NOT NULL,
    origin_y    double precision NOT NULL,
    cell_m      double precision NOT NULL CHECK (cell_m > 0),
    nx          integer NOT NULL CHECK (nx >= 0),
    ny          integer NOT NULL CHECK (ny >= 0),
    clearance_m bytea NOT NULL,
    surface_z_m bytea NOT NULL,
    headroom_m  bytea NOT NULL,
    CONSTRAINT graph_layers_pkey PRIMARY KEY (building_id, layer)
);
CREATE FUNCTION octonav.delete_graph() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    DELETE FROM octonav.graph_edges WHERE building_id = OLD.id;
    DELETE FROM octonav.graph_nodes WHERE building_id = OLD.id;
    RETURN OLD;
END;
$$;
CREATE TRIGGER buildings_delete_graph AFTER DELETE ON octonav.buildings
    FOR EACH ROW EXECUTE FUNCTION octonav.delete_graph();
COMMENT ON TABLE octonav.graph_layers IS
    'Leaf-resolution rasters of each walking surface (storey floor, flight, landing) in the local frame: '
    'nx * ny little-endian float32 values, x-major ([ix, iy]); cell [0, 0] has its minimum corner at '
    '(origin_x, origin_y). clearance_m and headroom_m are 0 and surface_z_m NaN where not walkable.';
"""


def _run_script(sql: str) -> None:
    """Run a multi-statement script straight through psycopg on the migration's connection."""
    dbapi_connection = op.get_bind().connection.dbapi_connection
    assert dbapi_connection is not None
    with dbapi_connection.cursor() as cursor:
        cursor.execute(sql)


def upgrade() -> None:
    _run_script(GRAPH_DDL)


def downgrade() -> None:
    _run_script("DROP TRIGGER IF EXISTS buildings_delete_graph ON octonav.buildings;"
                "DROP FUNCTION IF EXISTS octonav.delete_graph();"
                "DROP TABLE IF EXISTS octonav.graph_layers, octonav.graph_edges, octonav.graph_nodes;")

-- Graph: one partition per building, like the leaves. graph_nodes_<id> and graph_edges_<id> are loaded into
-- tables of their own, indexed and attached by the building's transaction, and re-processing drops the old
-- ones. COPY into the shared tables inserted every row into their n-D GiST indexes one at a time and left the
-- old rows to vacuum: 1.7 s of server CPU for 32 k nodes and 70 k edges, against 0.3 s into tables of their
-- own (2-core machine).
--
-- The primary keys are the only indexes: no query of octonav or of its views filters the graph by geometry,
-- and a building's graph is in its own local frame, so a spatial query means one building's partition (tens
-- of thousands of rows, read in milliseconds). Building the two n-D GiST indexes after the COPY would still
-- cost 1.3 s of server CPU for that graph.
DROP VIEW octonav.v_graph_edges, octonav.v_graph_nodes, octonav.v_walkable_area_per_storey;

ALTER TABLE octonav.graph_nodes RENAME TO graph_nodes_0006;
ALTER TABLE octonav.graph_nodes_0006 RENAME CONSTRAINT graph_nodes_pkey TO graph_nodes_0006_pkey;
ALTER INDEX octonav.graph_nodes_geom_idx RENAME TO graph_nodes_0006_geom_idx;
ALTER TABLE octonav.graph_edges RENAME TO graph_edges_0006;
ALTER TABLE octonav.graph_edges_0006 RENAME CONSTRAINT graph_edges_pkey TO graph_edges_0006_pkey;
ALTER INDEX octonav.graph_edges_geom_idx RENAME TO graph_edges_0006_geom_idx;

-- graph_nodes and graph_edges carry no foreign key (see 0002); a trigger on buildings drops a building's
-- partitions instead.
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
) PARTITION BY LIST (building_id);
COMMENT ON TABLE octonav.graph_nodes IS
    'Navigation graph nodes in the local octree frame [m]: footprint centre at the walking surface. '
    'An actor may use a node when width/2 <= clearance_m and height <= headroom_m. '
    'One partition graph_nodes_<building_id> per building.';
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
) PARTITION BY LIST (building_id);
COMMENT ON TABLE octonav.graph_edges IS
    'Undirected edges (src < dst) between graph_nodes of one building; step_m is |dz| of the ends. '
    'One partition graph_edges_<building_id> per building.';

-- the rows of every building that still exists move into its partitions
DO $$
DECLARE
    building bigint;
BEGIN
    FOR building IN
        SELECT b.id FROM octonav.buildings AS b
        WHERE EXISTS (SELECT FROM octonav.graph_nodes_0006 AS n WHERE n.building_id = b.id)
           OR EXISTS (SELECT FROM octonav.graph_edges_0006 AS e WHERE e.building_id = b.id)
        ORDER BY b.id
    LOOP
        EXECUTE format('CREATE TABLE octonav.%I PARTITION OF octonav.graph_nodes FOR VALUES IN (%s)',
                       'graph_nodes_' || building, building);
        EXECUTE format('CREATE TABLE octonav.%I PARTITION OF octonav.graph_edges FOR VALUES IN (%s)',
                       'graph_edges_' || building, building);
    END LOOP;
END;
$$;
INSERT INTO octonav.graph_nodes
    SELECT n.* FROM octonav.graph_nodes_0006 AS n JOIN octonav.buildings AS b ON b.id = n.building_id;
INSERT INTO octonav.graph_edges
    SELECT e.* FROM octonav.graph_edges_0006 AS e JOIN octonav.buildings AS b ON b.id = e.building_id;
DROP TABLE octonav.graph_nodes_0006, octonav.graph_edges_0006;

CREATE OR REPLACE FUNCTION octonav.delete_graph() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    EXECUTE format('DROP TABLE IF EXISTS octonav.%I, octonav.%I',
                   'graph_edges_' || OLD.id, 'graph_nodes_' || OLD.id);
    RETURN OLD;
END;
$$;

-- The views on the graph tables, as 0004 and 0006 made them, on the partitioned tables of 20_graph.sql (a view
-- follows the table it was made on, so the old tables' views were dropped with them).

-- node_area_m2 (the floor nodes' footprints) is the quick alternative: it leaves out standable cells that got
-- no node. storey_area_m2 is the storey detector's coarser estimate (floor columns with free headroom).
-- Decoding the rasters takes about 0.4 s per 100 k cells; filter by building_id.
CREATE OR REPLACE VIEW octonav.v_walkable_area_per_storey AS
    SELECT l.building_id, l.storey,
           sum(octonav.raster_nonzero_cells(l.clearance_m)) * min(l.cell_m) ^ 2 AS walkable_area_m2,
           (SELECT count(*) FROM octonav.graph_nodes n
            WHERE n.building_id = l.building_id AND n.storey = l.storey AND n.kind = 'floor') AS floor_nodes,
           (SELECT s.area_m2 FROM octonav.storeys s
            WHERE s.building_id = l.building_id AND s.number = l.storey AND NOT s.landing) AS storey_area_m2,
           (SELECT sum(n.size_m::float8 ^ 2) FROM octonav.graph_nodes n
            WHERE n.building_id = l.building_id AND n.storey = l.storey AND n.kind = 'floor') AS node_area_m2
    FROM octonav.graph_layers AS l
    WHERE l.kind = 'floor'
    GROUP BY l.building_id, l.storey;

-- Graph nodes and edges in all three frames.
CREATE OR REPLACE VIEW octonav.v_graph_nodes AS
    SELECT n.building_id, n.id AS node_id, n.storey, n.kind, n.clearance_m, n.headroom_m, n.size_m, n.layer,
           n.geom, f.geom_input, octonav.input_to_world(f.geom_input, b.georeference, b.srid) AS geom_world
    FROM octonav.graph_nodes AS n
    JOIN octonav.buildings AS b ON b.id = n.building_id
    CROSS JOIN LATERAL (SELECT octonav.local_to_input(
        n.geom, b.origin_x, b.origin_y, b.origin_z, b.rotation_deg) AS geom_input) AS f;

CREATE OR REPLACE VIEW octonav.v_graph_edges AS
    SELECT e.building_id, e.src, e.dst, e.kind, e.length_m, e.step_m, e.clearance_m, e.headroom_m,
           e.geom, f.geom_input, octonav.input_to_world(f.geom_input, b.georeference, b.srid) AS geom_world
    FROM octonav.graph_edges AS e
    JOIN octonav.buildings AS b ON b.id = e.building_id
    CROSS JOIN LATERAL (SELECT octonav.local_to_input(
        e.geom, b.origin_x, b.origin_y, b.origin_z, b.rotation_deg) AS geom_input) AS f;

-- the analysts' role reads the new tables and the views again (their partitions are read through them)
DO $$
BEGIN
    IF EXISTS (SELECT FROM pg_roles WHERE rolname = 'octonav_analyst') THEN
        GRANT SELECT ON octonav.graph_nodes, octonav.graph_edges, octonav.v_walkable_area_per_storey,
            octonav.v_graph_nodes, octonav.v_graph_edges TO octonav_analyst;
    END IF;
END;
$$;

-- octonav analysts' views (v_*). Installed (CREATE OR REPLACE) by migration 0004; safe to re-run.
-- CREATE OR REPLACE VIEW keeps existing columns: add new columns at the end of a view only.
-- Frames: storeys and stairs are in input coordinates (those of labelled.laz), leaves and the graph in the
-- building's local octree frame (input shifted by buildings.origin_* and rotated by rotation_deg about z).

-- Storeys and landings bottom-up, with the clear height under the ceiling.
--   SELECT number, floor_z, clear_height_m FROM octonav.v_storeys WHERE building_id = 1 AND NOT landing;
CREATE OR REPLACE VIEW octonav.v_storeys AS
    SELECT s.building_id, b.name AS building_name, s.position, s.number, s.landing,
           s.floor_z, s.ceiling_z, s.ceiling_z - s.floor_z AS clear_height_m, s.area_m2
    FROM octonav.storeys AS s
    JOIN octonav.buildings AS b ON b.id = s.building_id;

-- Stair flights with their rise, pitch and a check against the Dutch Bouwbesluit 2012 limits
-- (riser <= 0.21 m, tread >= 0.185 m, width >= 0.80 m; app/constants.py).
CREATE OR REPLACE VIEW octonav.v_stairs AS
    SELECT t.building_id, b.name AS building_name, t.id AS stair_id, t.bottom_storey, t.top_storey,
           t.direction, t.bottom_z, t.top_z, t.top_z - t.bottom_z AS rise_m,
           t.riser_m, t.tread_m, t.width_m,
           round((t.top_z - t.bottom_z) / nullif(t.riser_m, 0)) AS risers,
           degrees(atan2(t.riser_m, t.tread_m)) AS pitch_deg,
           (t.riser_m <= 0.21 AND t.tread_m >= 0.185 AND t.width_m >= 0.80) AS meets_bouwbesluit,
           ST_Area(t.footprint) AS footprint_m2, t.footprint
    FROM octonav.stairs AS t
    JOIN octonav.buildings AS b ON b.id = t.building_id;

-- Walkable area per storey from the navigation graph: the storey's floor layer raster (graph_layers, one
-- cell per octree leaf) counts the cells where an actor can stand (clearance_m > 0). These are the cells the
-- graph's floor nodes cover, at leaf resolution, so the figure does not depend on how nodes were merged.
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

-- Occupied leaves with class name, storey and geometry in the local frame: the box as a closed
-- POLYHEDRALSURFACE Z (for viewers) and its centre as a POINT Z; e.g. the wall leaves of storey 1:
--   SELECT code, ST_AsText(centre) FROM octonav.v_leaves_labelled
--   WHERE building_id = 1 AND class_name = 'wall' AND storey = 1;
CREATE OR REPLACE VIEW octonav.v_leaves_labelled AS
    SELECT l.building_id, l.level, l.code, l.class, n.name AS class_name, l.storey, l.point_count,
           l.nx, l.ny, l.nz,
           ST_SetSRID(Box3D(l.geom)::geometry, 0) AS geom,
           ST_LineInterpolatePoint(l.geom, 0.5) AS centre
    FROM octonav.leaves AS l
    LEFT JOIN octonav.leaf_class_names AS n USING (class)
    WHERE l.occupied;

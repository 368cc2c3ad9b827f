-- One frame for analysts: functions that map the local octree frame to input coordinates and input
-- coordinates to the georeferenced world CRS, and the geometry of every analysts' view in all three.
--
-- Frames (docs/sql.md):
--   local  leaves and graph as stored: input shifted by buildings.origin_* and turned by -rotation_deg
--          about z (metres, SRID 0);
--   input  the coordinates of the uploaded cloud and of labelled.laz; storeys and stairs are stored in it
--          (metres, SRID 0: the uploaded file's CRS is only recorded, in buildings.srid after georeferencing);
--   world  once a building is georeferenced (buildings.georeference, app/georef.py): X, Y = s R(theta) [x, y]
--          + [tx, ty], Z = z + tz, with the real SRID (buildings.srid); NULL before.

-- local -> input: turn by rotation_deg about z, then shift by the origin.
CREATE OR REPLACE FUNCTION octonav.local_to_input(
    g geometry, origin_x float8, origin_y float8, origin_z float8, rotation_deg float8)
RETURNS geometry LANGUAGE sql IMMUTABLE PARALLEL SAFE AS $$
    SELECT ST_SetSRID(ST_Translate(ST_RotateZ(g, radians(rotation_deg)), origin_x, origin_y, origin_z), 0)
$$;
COMMENT ON FUNCTION octonav.local_to_input(geometry, float8, float8, float8, float8) IS
    'Local octree frame -> input coordinates (buildings.origin_x/y/z, rotation_deg); SRID 0.';

-- input -> world: the similarity transform of the georeference record; NULL when there is none.
CREATE OR REPLACE FUNCTION octonav.input_to_world(g geometry, georeference jsonb, srid integer)
RETURNS geometry LANGUAGE sql IMMUTABLE PARALLEL SAFE AS $$
    SELECT CASE WHEN georeference IS NULL OR srid IS NULL THEN NULL ELSE ST_SetSRID(ST_Affine(g,
        s * cos(t), -s * sin(t), 0,
        s * sin(t),  s * cos(t), 0,
        0, 0, 1,
        (georeference -> 'translation' ->> 0)::float8,
        (georeference -> 'translation' ->> 1)::float8,
        (georeference -> 'translation' ->> 2)::float8), srid) END
    FROM (SELECT (georeference ->> 'scale')::float8 AS s,
                 radians((georeference ->> 'rotation_deg')::float8) AS t) AS p
$$;
COMMENT ON FUNCTION octonav.input_to_world(geometry, jsonb, integer) IS
    'Input coordinates -> the georeferenced world CRS (buildings.georeference, buildings.srid); NULL if none.';

-- Leaves: the stored box (local) and, at the end, its solid box and centre in input and world coordinates.
CREATE OR REPLACE VIEW octonav.v_leaves_labelled AS
    SELECT l.building_id, l.level, l.code, l.class, n.name AS class_name, l.storey, l.point_count,
           l.nx, l.ny, l.nz,
           ST_SetSRID(Box3D(l.geom)::geometry, 0) AS geom,
           ST_LineInterpolatePoint(l.geom, 0.5) AS centre,
           f.geom_input, f.centre_input,
           octonav.input_to_world(f.geom_input, b.georeference, b.srid) AS geom_world,
           octonav.input_to_world(f.centre_input, b.georeference, b.srid) AS centre_world
    FROM octonav.leaves AS l
    JOIN octonav.buildings AS b ON b.id = l.building_id
    LEFT JOIN octonav.leaf_class_names AS n USING (class)
    CROSS JOIN LATERAL (SELECT
        octonav.local_to_input(ST_SetSRID(Box3D(l.geom)::geometry, 0),
                               b.origin_x, b.origin_y, b.origin_z, b.rotation_deg) AS geom_input,
        octonav.local_to_input(ST_LineInterpolatePoint(l.geom, 0.5),
                               b.origin_x, b.origin_y, b.origin_z, b.rotation_deg) AS centre_input) AS f
    WHERE l.occupied;

-- Stairs: the footprint is stored in input coordinates; its world polygon at the end.
CREATE OR REPLACE VIEW octonav.v_stairs AS
    SELECT t.building_id, b.name AS building_name, t.id AS stair_id, t.bottom_storey, t.top_storey,
           t.direction, t.bottom_z, t.top_z, t.top_z - t.bottom_z AS rise_m,
           t.riser_m, t.tread_m, t.width_m,
           round((t.top_z - t.bottom_z) / nullif(t.riser_m, 0)) AS risers,
           degrees(atan2(t.riser_m, t.tread_m)) AS pitch_deg,
           (t.riser_m <= 0.21 AND t.tread_m >= 0.185 AND t.width_m >= 0.80) AS meets_bouwbesluit,
           ST_Area(t.footprint) AS footprint_m2, t.footprint,
           octonav.input_to_world(t.footprint, b.georeference, b.srid) AS footprint_world
    FROM octonav.stairs AS t
    JOIN octonav.buildings AS b ON b.id = t.building_id;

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

-- the analysts' role reads the new views and runs the new functions (30_role of 0004 granted the older ones)
DO $$
BEGIN
    IF EXISTS (SELECT FROM pg_roles WHERE rolname = 'octonav_analyst') THEN
        GRANT SELECT ON octonav.v_graph_nodes, octonav.v_graph_edges TO octonav_analyst;
        GRANT EXECUTE ON FUNCTION octonav.local_to_input(geometry, float8, float8, float8, float8),
            octonav.input_to_world(geometry, jsonb, integer) TO octonav_analyst;
    END IF;
END;
$$;

-- Leaves: a building's partition leaves_<id> is itself partitioned by occupied into leaves_<id>_full and
-- leaves_<id>_empty (app.db.repository.save_building). The two load side by side, the empty leaves are
-- indexed while the full ones still load, and their two primary keys build in half the time of one over
-- both (1.6 s against 3.5 s of server CPU for 1.7 M full and 0.9 M empty leaves, 2-core machine). Partitions
-- of buildings saved before keep their one table until they are saved again.
--
-- A partitioned table's primary key must hold its partition keys, so occupied joins the key (a cell is still
-- full or empty, never both: the octree's full and empty leaves tile the root cube once).
ALTER TABLE octonav.leaves DROP CONSTRAINT leaves_pkey;
ALTER TABLE octonav.leaves ADD CONSTRAINT leaves_pkey PRIMARY KEY (building_id, occupied, level, code);

-- The partial GiST of the occupied leaves' footprints served only the footprint queries with &&, and its
-- build was the costliest step of a save (3.9 s of server CPU for 1.7 M occupied leaves). Those queries use
-- &&& and the 3-D BRIN now (a 2-D area and a leaf are compared on x and y), which finds empty leaves too:
-- the occupied leaves under a 2 m x 2 m footprint through three storeys in 0.2 s instead of 0.04 s, 0.03 s
-- with a 1 m z band. A save ANALYZEs geom at once, so the planner has the correlation it costs a BRIN by
-- (without it, it never picks one: a 2 m x 2 m x 1 m box of occupied leaves took a 0.9 s sequential scan,
-- now 0.02 s).
DROP INDEX octonav.leaves_geom_gist;
COMMENT ON COLUMN octonav.leaves.geom IS
    'The leaf box''s min->max corner diagonal in the local frame (SRID 0). '
    'Its 3-D bounding box IS the leaf box, '
    'so "geom &&& ST_3DMakeBox(a, b)" (3-D BRIN index) finds exactly the leaves touching a box '
    '(bounding boxes are float4, rounded outwards), and "geom &&& area" with a 2-D area those whose '
    'footprint box touches its box. A two-point line is fixed-width EWKB, which lets octonav bulk-load '
    'leaves with binary COPY; use Box3D(geom) or octonav.leaf_solid() for the solid.';

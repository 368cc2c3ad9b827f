-- octonav analysts' views. Installed (CREATE OR REPLACE) by the migrations; safe to re-run.

-- Class codes of leaves.class and of the LAS classification written by octonav (app/constants.py).
CREATE OR REPLACE VIEW octonav.leaf_class_names (class, name) AS
    VALUES (1::smallint, 'unclassified'), (64::smallint, 'floor'), (65::smallint, 'ceiling'),
           (66::smallint, 'wall'), (67::smallint, 'stair'), (68::smallint, 'obstacle');

-- Occupied leaves with their box and class name; e.g. every wall leaf of storey 1 of building 7:
--   SELECT * FROM octonav.full_leaves WHERE building_id = 7 AND class_name = 'wall' AND storey = 1;
-- Box queries should use the GiST index on leaves.geom with &&& (n-D bounding boxes), e.g.
--   SELECT code FROM octonav.leaves
--   WHERE building_id = 7 AND geom &&& ST_3DMakeBox(ST_MakePoint(0, 0, 0), ST_MakePoint(2, 2, 3));
CREATE OR REPLACE VIEW octonav.full_leaves AS
    SELECT l.building_id, l.level, l.code, l.point_count, l.class, n.name AS class_name, l.storey,
           l.nx, l.ny, l.nz, Box3D(l.geom) AS box
    FROM octonav.leaves AS l
    LEFT JOIN octonav.leaf_class_names AS n USING (class)
    WHERE l.occupied;

-- Rows per building: a quick check after processing.
CREATE OR REPLACE VIEW octonav.building_counts AS
    SELECT b.id AS building_id, b.organisation, b.name,
           (SELECT count(*) FROM octonav.leaves l WHERE l.building_id = b.id AND l.occupied) AS full_leaves,
           (SELECT count(*) FROM octonav.leaves l WHERE l.building_id = b.id AND NOT l.occupied) AS empty_leaves,
           (SELECT count(*) FROM octonav.storeys s WHERE s.building_id = b.id) AS storeys,
           (SELECT count(*) FROM octonav.stairs t WHERE t.building_id = b.id) AS stairs
    FROM octonav.buildings AS b;

-- octonav analysts' functions: Morton codes and leaf boxes in a building's local octree frame.
--
-- A node at level L (0 = root cube, buildings.depth = leaf size) has a code of 3 L bits: one octant digit
-- per level, most significant first, digit = x + 2 y + 4 z. Equivalently bit 3b of the code is bit b of the
-- cell coordinate i, bit 3b+1 of j and bit 3b+2 of k. A code means a node only together with its level.
-- Installed (CREATE OR REPLACE) by the migrations; safe to re-run.

CREATE OR REPLACE FUNCTION octonav.decode_code(code bigint, level integer,
                                               OUT i integer, OUT j integer, OUT k integer)
LANGUAGE plpgsql IMMUTABLE STRICT PARALLEL SAFE AS $$
DECLARE
    b integer;
BEGIN
    IF level < 0 OR level > 21 THEN
        RAISE EXCEPTION 'octree level must be within 0..21, got %', level;
    END IF;
    IF code < 0 OR (level < 21 AND code >= (1::bigint << (3 * level))) THEN
        RAISE EXCEPTION 'code % does not fit level % (needs 0 <= code < 8^level)', code, level;
    END IF;
    i := 0; j := 0; k := 0;
    FOR b IN 0 .. level - 1 LOOP
        i := i | (((code >> (3 * b)) & 1)::integer << b);
        j := j | (((code >> (3 * b + 1)) & 1)::integer << b);
        k := k | (((code >> (3 * b + 2)) & 1)::integer << b);
    END LOOP;
END;
$$;

COMMENT ON FUNCTION octonav.decode_code(bigint, integer) IS
    'Integer cell coordinates (i, j, k) of an octree node at its own level; digit = x + 2y + 4z, root first.';

CREATE OR REPLACE FUNCTION octonav.leaf_box(building_id bigint, code bigint, level integer)
RETURNS box3d
LANGUAGE sql STABLE STRICT PARALLEL SAFE AS $$
    SELECT ST_3DMakeBox(
        ST_MakePoint(b.root_x + d.i * s.side_m, b.root_y + d.j * s.side_m, b.root_z + d.k * s.side_m),
        ST_MakePoint(b.root_x + (d.i + 1) * s.side_m, b.root_y + (d.j + 1) * s.side_m,
                     b.root_z + (d.k + 1) * s.side_m))
    FROM octonav.buildings AS b
    CROSS JOIN LATERAL octonav.decode_code(leaf_box.code, leaf_box.level) AS d
    CROSS JOIN LATERAL (SELECT b.leaf_size_m * power(2, b.depth - leaf_box.level) AS side_m) AS s
    WHERE b.id = leaf_box.building_id
$$;

COMMENT ON FUNCTION octonav.leaf_box(bigint, bigint, integer) IS
    'Box of an octree node (any level, stored or not) in the building''s local frame [m].';

CREATE OR REPLACE FUNCTION octonav.leaf_solid(building_id bigint, code bigint, level integer)
RETURNS geometry
LANGUAGE sql STABLE STRICT PARALLEL SAFE AS $$
    SELECT ST_SetSRID(octonav.leaf_box(building_id, code, level)::geometry, 0)
$$;

COMMENT ON FUNCTION octonav.leaf_solid(bigint, bigint, integer) IS
    'The node box as a closed POLYHEDRALSURFACE Z (six faces) in the local frame, SRID 0, for viewers.';

-- octonav analysts' functions that need the whole schema (graph tables, migration 0002 and later).
-- Installed (CREATE OR REPLACE) by migration 0004 after ../functions.sql and ../views.sql; safe to re-run.

CREATE OR REPLACE FUNCTION octonav.encode_code(i integer, j integer, k integer, level integer)
RETURNS bigint
LANGUAGE plpgsql IMMUTABLE STRICT PARALLEL SAFE AS $$
DECLARE
    b integer;
    code bigint := 0;
BEGIN
    IF level < 0 OR level > 21 THEN
        RAISE EXCEPTION 'octree level must be within 0..21, got %', level;
    END IF;
    IF least(i, j, k) < 0 OR greatest(i, j, k) >= (1::bigint << level) THEN
        RAISE EXCEPTION 'cell (%, %, %) is outside level % (needs 0 <= i, j, k < 2^level)', i, j, k, level;
    END IF;
    FOR b IN 0 .. level - 1 LOOP
        code := code | (((i >> b) & 1)::bigint << (3 * b))
                     | (((j >> b) & 1)::bigint << (3 * b + 1))
                     | (((k >> b) & 1)::bigint << (3 * b + 2));
    END LOOP;
    RETURN code;
END;
$$;

COMMENT ON FUNCTION octonav.encode_code(integer, integer, integer, integer) IS
    'Morton code of cell (i, j, k) at a level: the inverse of octonav.decode_code.';

CREATE OR REPLACE FUNCTION octonav.code_path(code bigint, level integer)
RETURNS text
LANGUAGE sql IMMUTABLE STRICT PARALLEL SAFE AS $$
    -- one octant digit (x + 2y + 4z) per level, root first: the path from the root cube down to the node
    SELECT coalesce(string_agg(((code >> (3 * (level - 1 - d))) & 7)::text, '' ORDER BY d), '')
    FROM generate_series(0, level - 1) AS d
$$;

COMMENT ON FUNCTION octonav.code_path(bigint, integer) IS
    'Octant digits of a node root first, e.g. ''07'' = octant 7 of octant 0 (digits >= 4 are upper octants).';

CREATE OR REPLACE FUNCTION octonav.code_ancestor(code bigint, level integer, ancestor_level integer)
RETURNS bigint
LANGUAGE plpgsql IMMUTABLE STRICT PARALLEL SAFE AS $$
BEGIN
    IF ancestor_level < 0 OR ancestor_level > level THEN
        RAISE EXCEPTION 'ancestor level % must be within 0..%', ancestor_level, level;
    END IF;
    RETURN code >> (3 * (level - ancestor_level));
END;
$$;

COMMENT ON FUNCTION octonav.code_ancestor(bigint, integer, integer) IS
    'Code of the node''s ancestor at a coarser level (drop 3 bits per level).';

CREATE OR REPLACE FUNCTION octonav.raster_nonzero_cells(raster bytea)
RETURNS bigint
LANGUAGE sql IMMUTABLE STRICT PARALLEL SAFE AS $$
    -- float32 cells of a graph_layers raster whose bytes are not all zero; clearance_m is 0.0 exactly where
    -- the layer is not walkable. One hex encoding and one regular-expression pass: get_byte per cell would
    -- decompress the (TOAST-compressed) raster once per call (measured: 100 k cells 0.4 s against 219 s).
    SELECT count(*) FROM regexp_matches(encode(raster, 'hex'), '.{8}', 'g') AS cell WHERE cell[1] <> '00000000'
$$;

COMMENT ON FUNCTION octonav.raster_nonzero_cells(bytea) IS
    'Number of non-zero little-endian float32 cells of a graph_layers raster (walkable cells of clearance_m).';

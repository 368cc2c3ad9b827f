-- Read-only group role for analysts: members may read every octonav table and view (not the API key hashes)
-- and nothing else. NOLOGIN: grant it to real login roles, e.g.
--   CREATE ROLE alice LOGIN PASSWORD '...' IN ROLE octonav_analyst;
-- Idempotent; where the migrating user may not create roles, it skips with a NOTICE.
DO $$
BEGIN
    IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'octonav_analyst') THEN
        BEGIN
            CREATE ROLE octonav_analyst NOLOGIN;
        EXCEPTION WHEN insufficient_privilege THEN
            RAISE NOTICE 'octonav_analyst not created (no CREATEROLE privilege); ask an administrator';
            RETURN;
        END;
    END IF;
    GRANT USAGE ON SCHEMA octonav TO octonav_analyst;
    GRANT SELECT ON ALL TABLES IN SCHEMA octonav TO octonav_analyst;
    REVOKE ALL ON octonav.api_keys FROM octonav_analyst;
    GRANT EXECUTE ON ALL FUNCTIONS IN SCHEMA octonav TO octonav_analyst;
    -- tables created later by the same (migrating) user, e.g. each building's leaves partition
    ALTER DEFAULT PRIVILEGES IN SCHEMA octonav GRANT SELECT ON TABLES TO octonav_analyst;
END;
$$;

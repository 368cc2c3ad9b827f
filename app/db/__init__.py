"""Storage: PostgreSQL + PostGIS (embedded by default), Alembic migrations, bulk COPY and repositories."""

"""Public ids of buildings and jobs: random, unique, what the REST API shows (``app.public_ids``).

Adding a column whose default is volatile rewrites the table and evaluates the default per row, so every
existing building and job gets its own id here; new rows get one from the same default.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-22
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# frozen text: later changes of app.public_ids must not change what this revision did
UPGRADE = """
ALTER TABLE octonav.buildings
    ADD COLUMN public_id text NOT NULL DEFAULT 'bld_' || replace(gen_random_uuid()::text, '-', '');
ALTER TABLE octonav.buildings ADD CONSTRAINT buildings_public_id_key UNIQUE (public_id);
COMMENT ON COLUMN octonav.buildings.public_id IS
    'The id the REST API shows: bld_ and 32 hex digits of a random UUID; id stays internal.';
ALTER TABLE octonav.jobs
    ADD COLUMN public_id text NOT NULL DEFAULT 'job_' || replace(gen_random_uuid()::text, '-', '');
ALTER TABLE octonav.jobs ADD CONSTRAINT jobs_public_id_key UNIQUE (public_id);
COMMENT ON COLUMN octonav.jobs.public_id IS
    'The id the REST API shows: job_ and 32 hex digits of a random UUID; id stays internal.';
"""

DOWNGRADE = """
ALTER TABLE octonav.jobs DROP COLUMN IF EXISTS public_id;
ALTER TABLE octonav.buildings DROP COLUMN IF EXISTS public_id;
"""


def upgrade() -> None:
    op.execute(UPGRADE)


def downgrade() -> None:
    op.execute(DOWNGRADE)

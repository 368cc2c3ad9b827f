"""Public ids of buildings and jobs: what the REST API shows instead of the sequential row ids.

A public id is a kind prefix and the 32 hex digits of a random UUID (version 4: 122 random bits), e.g.
``bld_3f2b9c0e6d1a4b7e8c5d2f1a0b9e8d7c``. The database makes them (the columns' default, migration 0005),
so every insert of a building or job, through the API, a worker or ``octonav process --db``, gets one.
Row ids stay internal: they are sequential across organisations and would reveal how many buildings and
jobs the others have.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from sqlalchemy import TextClause, text

BUILDING_PREFIX = "bld_"
JOB_PREFIX = "job_"
#: characters after the prefix
RANDOM_CHARS = 32
BUILDING_ID_PATTERN = rf"^{BUILDING_PREFIX}[0-9a-f]{{{RANDOM_CHARS}}}$"
JOB_ID_PATTERN = rf"^{JOB_PREFIX}[0-9a-f]{{{RANDOM_CHARS}}}$"

_BUILDING_ID = re.compile(BUILDING_ID_PATTERN)
_JOB_ID = re.compile(JOB_ID_PATTERN)


def column_default_sql(prefix: str) -> TextClause:
    """The SQL expression of a new public id with ``prefix`` (the columns' default)."""
    return text(f"'{prefix}' || replace(gen_random_uuid()::text, '-', '')")


def is_building_id(text: str) -> bool:
    """Whether ``text`` has the form of a building's public id (it may still name no building).

    >>> is_building_id("bld_" + "0" * 32), is_building_id("17"), is_building_id("job_" + "0" * 32)
    (True, False, False)
    """
    return _BUILDING_ID.fullmatch(text) is not None


def is_job_id(text: str) -> bool:
    """Whether ``text`` has the form of a job's public id (it may still name no job)."""
    return _JOB_ID.fullmatch(text) is not None


@dataclass(frozen=True)
class RowRef:
    """A building or a job: the row id for queries, the public id for every answer."""

    id: int
    public_id: str

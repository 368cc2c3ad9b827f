"""Processing jobs: submission (row + queue entry in one transaction), state, retry, batch scans.

The names below load :mod:`app.jobs.repository` (SQLAlchemy, procrastinate) on first use, so the command
line, which imports :mod:`app.jobs.cli` at start-up, stays quick.
"""

from typing import Any

__all__ = ["get_job", "retry_job", "submit_processing"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from app.jobs import repository

        return getattr(repository, name)
    raise AttributeError(f"module 'app.jobs' has no attribute {name!r}")

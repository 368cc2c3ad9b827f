"""Processing jobs: submission (row + queue entry in one transaction), state, retry, batch scans."""

from app.jobs.repository import get_job, retry_job, submit_processing

__all__ = ["get_job", "retry_job", "submit_processing"]

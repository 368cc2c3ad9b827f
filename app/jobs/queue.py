"""Deferring procrastinate jobs on the caller's own transaction.

The jobs row and its queue entry must commit together (a crash never leaves an upload without a job), so
the procrastinate job is inserted on the psycopg connection of the SQLAlchemy transaction that records the
upload. A :class:`~procrastinate.manager.JobManager` over a never-opened ``SyncPsycopgConnector`` does exactly
that (``defer_job(job, connection=...)`` runs ``procrastinate_defer_jobs_v1`` on the given connection) and
works the same in the API process and inside a running worker, whose own connector is asynchronous.
"""

from __future__ import annotations

from procrastinate import SyncPsycopgConnector
from procrastinate.jobs import Job
from procrastinate.manager import JobManager
from sqlalchemy import Connection

PROCESS_TASK = "octonav.process_job"
PROCESS_QUEUE = "processing"
BATCH_QUEUE = "batch"
#: batch tasks (stalled-job recovery, purge, re-process) run before waiting processing jobs
BATCH_PRIORITY = 10

_MANAGER = JobManager(SyncPsycopgConnector())


def building_lock(organisation: str, source_sha256: str) -> str:
    """Procrastinate lock: two jobs on the same building never run at the same time."""
    return f"building:{organisation}:{source_sha256}"


def defer_processing(connection: Connection, job_id: int, *, lock: str) -> int:
    """Queue ``octonav.process_job(job_id=...)`` inside ``connection``'s open transaction.

    Returns the procrastinate job id (``procrastinate_jobs.id``); nothing is visible to workers until the
    caller commits.
    """
    driver_connection = connection.connection.driver_connection
    assert driver_connection is not None
    job = Job(
        id=None,
        queue=PROCESS_QUEUE,
        lock=lock,
        queueing_lock=None,
        task_name=PROCESS_TASK,
        task_kwargs={"job_id": int(job_id)},
    )
    deferred = _MANAGER.defer_job(job, connection=driver_connection)
    assert deferred.id is not None
    return deferred.id

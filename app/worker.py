"""Procrastinate worker: runs processing jobs and the periodic batch tasks.

Several workers on several machines may share one database: procrastinate hands each job to one worker, and
jobs on the same building share a lock so they never run at the same time. A worker that dies (SIGKILL,
power loss) leaves its job in ``doing``; the periodic ``recover_stalled`` task finds such jobs by the dead
worker's heartbeat (``get_stalled_jobs``) and queues them again. Re-processing is safe because the pipeline
replaces a building's rows in one transaction, upserting it by (organisation, source sha256).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import socket
from pathlib import Path
from typing import Any

import procrastinate
import psycopg
import sqlalchemy.exc
from procrastinate import JobContext, PsycopgConnector, RetryStrategy
from pydantic import Field, ValidationError
from pydantic_settings import BaseSettings, SettingsConfigDict

from app import pipeline, storage
from app.config import PipelineConfig
from app.errors import DatabaseUnavailable, InvalidConfig, OctonavError
from app.jobs import queue
from app.jobs import repository as jobs_repository
from app.jobs.batch import purge_orphan_uploads
from app.timing import BuildContext

logger = logging.getLogger("octonav.worker")
ENV_PREFIX = "OCTONAV_WORKER_"
INTERNAL_ERROR = "internal_error"
#: an upload file no job or building refers to is deleted by the purge task once it is this old [s]
ORPHAN_UPLOAD_AGE_S = 3600.0
#: first and longest wait before the worker opens its database connections again [s]
RECONNECT_FIRST_S, RECONNECT_MAX_S = 1.0, 30.0
#: what a lost database looks like from procrastinate and psycopg (a pool timeout is an OperationalError)
CONNECTION_ERRORS = (
    procrastinate.exceptions.ConnectorException,
    psycopg.OperationalError,
    DatabaseUnavailable,
)
#: ... and from a job's own database work (SQLAlchemy wraps psycopg's errors)
CONNECTION_LOST = (DatabaseUnavailable, psycopg.OperationalError, sqlalchemy.exc.OperationalError)


class WorkerSettings(BaseSettings):
    """Timing of the worker and its batch tasks; each field can be set by ``$OCTONAV_WORKER_<FIELD>``."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, frozen=True, use_attribute_docstrings=True)

    stalled_after_s: float = Field(30.0, ge=1)
    """[Units: s] [Limit: >= 1] A worker whose heartbeat is older than this is dead; its jobs are retried."""
    recover_every_s: int = Field(30, ge=1)
    """[Units: s] [Limit: >= 1] Period of the stalled-job recovery task."""
    purge_every_s: int = Field(3600, ge=1)
    """[Units: s] [Limit: >= 1] Period of the purge task."""
    purge_after_s: float = Field(7 * 24 * 3600.0, ge=0)
    """[Units: s] [Limit: >= 0] Finished jobs older than this are deleted by the purge task."""
    reprocess_every_s: int = Field(60, ge=1)
    """[Units: s] [Limit: >= 1] Period of the task that queues buildings flagged ``reprocess_requested``."""
    max_attempts: int = Field(3, ge=1)
    """[Units: attempts] [Limit: >= 1] Tries of a job failing with an unexpected (non-input) error."""
    retry_wait_s: int = Field(10, ge=0)
    """[Units: s] [Limit: >= 0] Wait before an automatic retry."""

    def __init__(self, **values: Any) -> None:
        try:
            super().__init__(**values)
        except ValidationError as exc:
            problems = "; ".join(
                f"{ENV_PREFIX}{'.'.join(map(str, e['loc'])).upper()}: {e['msg']}" for e in exc.errors()
            )
            raise InvalidConfig(f"worker settings: {problems}") from None

    @classmethod
    def from_env(cls, **overrides: float | int | None) -> WorkerSettings:
        """Defaults < ``$OCTONAV_WORKER_<FIELD>`` < ``overrides`` that are not None."""
        return cls(**{k: v for k, v in overrides.items() if v is not None})

    @property
    def heartbeat_s(self) -> float:
        """Heartbeat period: three beats fit in ``stalled_after_s`` so one late beat is no false alarm."""
        return min(10.0, self.stalled_after_s / 3)


def cron_every(seconds: int) -> str:
    """A procrastinate cron (6th column = seconds) firing about every ``seconds``.

    >>> cron_every(5), cron_every(120), cron_every(7200)
    ('* * * * * */5', '*/2 * * * *', '0 */2 * * *')
    """
    if seconds < 60:
        return f"* * * * * */{seconds}"
    if seconds < 3600:
        return f"*/{seconds // 60} * * * *"
    return f"0 */{min(seconds // 3600, 23)} * * *"


def _progress_recorder(url: str, job_id: int):
    """``on_stage`` callback writing stage + percent into the jobs row; progress never goes backwards
    (the database sub-stages of "write" are not in ``STAGES`` and report 0)."""
    done_pct = [0.0]

    def on_stage(stage: str, fraction_done: float) -> None:
        done_pct[0] = max(done_pct[0], 100.0 * fraction_done)
        jobs_repository.set_progress(url, job_id, stage, done_pct[0])

    return on_stage


def run_job(url: str, job_id: int, *, final_attempt: bool = True) -> str:
    """Process job ``job_id`` once; returns its new state (``succeeded``/``failed``/``queued``).

    Bad input (an :class:`OctonavError` other than :class:`DatabaseUnavailable`) fails the job for good.
    A lost database (:data:`CONNECTION_LOST`) never does: it is re-raised for a retry. Any other error is
    recorded and re-raised so procrastinate retries it, unless ``final_attempt``.
    """
    row = jobs_repository.start_attempt(url, job_id)
    if row is None:
        logger.warning("job %s no longer exists; nothing to do", job_id)
        return "gone"
    staging = storage.staging_dir(job_id)
    # messages reach the job's owner: their files are named by role, the server's paths never appear
    roles = {row["source_path"]: "the uploaded file"}
    if row["trajectory_path"]:
        roles[row["trajectory_path"]] = "the uploaded trajectory"
    try:
        config = PipelineConfig.from_dict(row["params"] or {})
        trajectory_path = row["trajectory_path"]
        result = pipeline.process(
            Path(row["source_path"]),
            staging,
            trajectory_path=Path(trajectory_path) if trajectory_path else None,
            config=config,
            database_url=url,
            name=row["name"],
            organisation=row["organisation"],
            ctx=BuildContext(stage_order=pipeline.STAGES, on_stage=_progress_recorder(url, job_id)),
        )
        assert result.building_id is not None
        storage.publish_building_dir(staging, result.building_id)
        jobs_repository.finish_succeeded(url, job_id, result.building_id, row["source_path"])
        return "succeeded"
    except CONNECTION_LOST as error:
        # an outage is never the job's fault: recorded if possible, never final, retried (and, should the
        # queue give up during the outage, queued again by the recovery task: requeue_orphans)
        storage.discard_dir(staging)
        with contextlib.suppress(DatabaseUnavailable):
            jobs_repository.finish_failed(
                url, job_id, DatabaseUnavailable.code, storage.redact_paths(str(error), roles), final=False
            )
        raise
    except OctonavError as error:
        storage.discard_dir(staging)
        message = storage.redact_paths(str(error), roles)
        jobs_repository.finish_failed(url, job_id, error.code, message)
        return "failed"
    except Exception as error:
        storage.discard_dir(staging)
        message = storage.redact_paths(f"{type(error).__name__}: {error}", roles)
        jobs_repository.finish_failed(url, job_id, INTERNAL_ERROR, message, final=final_attempt)
        if final_attempt:
            logger.exception("job %s failed", job_id)
            return "failed"
        raise


def create_app(url: str, settings: WorkerSettings | None = None) -> procrastinate.App:
    """The procrastinate App on ``url`` with the processing task and the periodic batch tasks."""
    settings = settings or WorkerSettings()
    app = procrastinate.App(connector=PsycopgConnector(conninfo=url))

    @app.task(
        name=queue.PROCESS_TASK,
        queue=queue.PROCESS_QUEUE,
        pass_context=True,
        # RetryStrategy(max_attempts=0) would mean "no limit", so one attempt is spelled retry=False
        retry=(
            RetryStrategy(max_attempts=settings.max_attempts - 1, wait=settings.retry_wait_s)
            if settings.max_attempts > 1
            else False
        ),
    )
    def process_job(context: JobContext, job_id: int) -> str:
        assert context.job is not None
        # procrastinate counts earlier attempts, so this is the last one when the strategy allows no more
        final = context.job.attempts >= settings.max_attempts - 1
        return run_job(url, job_id, final_attempt=final)

    def batch_task(name: str, every_s: int):
        """Periodic task on the batch queue; the queueing lock keeps at most one run waiting."""

        def decorate(func):
            task = app.task(
                name=name, queue=queue.BATCH_QUEUE, priority=queue.BATCH_PRIORITY, queueing_lock=name
            )
            return app.periodic(cron=cron_every(every_s), periodic_id=name)(task(func))

        return decorate

    @batch_task("octonav.recover_stalled", settings.recover_every_s)
    async def recover_stalled(timestamp: int) -> int:
        stalled = await app.job_manager.get_stalled_jobs(
            task_name=queue.PROCESS_TASK, seconds_since_heartbeat=settings.stalled_after_s
        )
        count = len(await asyncio.to_thread(jobs_repository.requeue_orphans, url))
        for job in stalled:
            try:
                await app.job_manager.retry_job(job)
            except procrastinate.exceptions.ConnectorException:
                continue  # another worker's recovery got there first (the job is no longer "doing")
            logger.warning("job %s of dead worker %s queued again", job.id, job.worker_id)
            count += 1
        return count

    @batch_task("octonav.purge_jobs", settings.purge_every_s)
    def purge_jobs(timestamp: int) -> list[int]:
        jobs_removed, queue_removed = jobs_repository.purge_finished(url, settings.purge_after_s)
        uploads_removed = purge_orphan_uploads(url, ORPHAN_UPLOAD_AGE_S)
        return [jobs_removed, queue_removed, len(uploads_removed)]

    @batch_task("octonav.reprocess_flagged", settings.reprocess_every_s)
    def reprocess_flagged(timestamp: int) -> list[int]:
        return jobs_repository.submit_reprocessing(url)

    return app


async def run_worker_async(
    url: str, *, concurrency: int = 1, settings: WorkerSettings | None = None, name: str | None = None
) -> None:
    """Run until SIGINT/SIGTERM: ``concurrency`` processing slots plus one batch slot.

    The batch queue has its own procrastinate worker in this process so recovery, purge and re-process run
    on time even while every processing slot is busy for minutes. A stop signal lets running jobs finish.

    Losing the database (a restart, a network cut) does not end the worker: it opens its connections
    again with exponential backoff (``RECONNECT_FIRST_S`` doubling up to ``RECONNECT_MAX_S``). A job that
    was running then is left in ``doing`` under this worker's old heartbeat; the recovery task queues it
    again once that heartbeat is older than ``stalled_after_s``, and re-processing replaces the building's
    rows, so it finishes exactly once.
    """
    settings = settings or WorkerSettings()
    name = name or f"octonav-{socket.gethostname()}-{os.getpid()}"
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    wait_s = RECONNECT_FIRST_S
    while not stop.is_set():
        started = loop.time()
        try:
            await _serve_until_stopped(url, concurrency, settings, name, stop)
        except CONNECTION_ERRORS as error:
            if stop.is_set():
                break
            if loop.time() - started > RECONNECT_MAX_S:
                wait_s = RECONNECT_FIRST_S  # it ran for a while: a new outage starts the backoff afresh
            logger.warning("database connection lost (%s); reconnecting in %.0f s", error, wait_s)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=wait_s)
            wait_s = min(2 * wait_s, RECONNECT_MAX_S)


async def _serve_until_stopped(
    url: str, concurrency: int, settings: WorkerSettings, name: str, stop: asyncio.Event
) -> None:
    """One life of the two procrastinate workers on one connection pool; returns when ``stop`` is set,
    raises when a worker fails (e.g. :data:`CONNECTION_ERRORS`)."""
    app = create_app(url, settings)
    common: dict[str, Any] = {
        "update_heartbeat_interval": settings.heartbeat_s,
        "stalled_worker_timeout": settings.stalled_after_s,
        "install_signal_handlers": False,  # run_worker_async's handler stops both workers
    }
    async with app.open_async():
        runs = [
            asyncio.create_task(
                app.run_worker_async(
                    queues=[queue.PROCESS_QUEUE], concurrency=concurrency, name=name, **common
                )
            ),
            asyncio.create_task(
                app.run_worker_async(
                    queues=[queue.BATCH_QUEUE], concurrency=1, name=f"{name}-batch", **common
                )
            ),
        ]
        stopping = asyncio.create_task(stop.wait())
        done, _ = await asyncio.wait([*runs, stopping], return_when=asyncio.FIRST_COMPLETED)
        # cancelling run_worker_async is procrastinate's graceful stop (running jobs finish first)
        for task in (*runs, stopping):
            task.cancel()
        await asyncio.gather(*runs, return_exceptions=True)
        for run in runs:
            if run in done and not run.cancelled() and run.exception() is not None:
                raise run.exception()  # type: ignore[misc]


def run_worker(
    url: str, *, concurrency: int = 1, settings: WorkerSettings | None = None, name: str | None = None
) -> None:
    """Synchronous :func:`run_worker_async` (``octonav worker``)."""
    asyncio.run(run_worker_async(url, concurrency=concurrency, settings=settings, name=name))

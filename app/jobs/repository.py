"""The only SQL on ``octonav.jobs``: submission, state transitions, retry, purge and re-process scans.

State machine of a job row::

    queued -> running -> succeeded
                      -> failed -> (retry_job) queued
    running -> running            a stalled job picked up again (attempts + 1)
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from sqlalchemy import BigInteger, Connection, and_, column, delete, func, insert, select, text, union, update

from app.config import PipelineConfig
from app.db import tables
from app.db.connection import transaction
from app.errors import Conflict, NotFound
from app.jobs import queue
from app.public_ids import RowRef, is_job_id
from app.storage import StoredFile, is_received, publish_upload

JOBS = tables.jobs
ACTIVE_STATES = ("queued", "running")
FINISHED_STATES = ("succeeded", "failed")
#: the message of every unknown job: missing, malformed id and another organisation's are alike
NO_JOB = "no job with this id"
#: the keys :func:`get_job` returns (the API's job resource)
PUBLIC_COLUMNS = (
    "id",
    "state",
    "stage",
    "progress_pct",
    "error_code",
    "error_message",
    "building_id",
    "attempts",
    "name",
    "filename",
    "created_at",
    "started_at",
    "finished_at",
)


def _public_columns() -> list[Any]:
    """The columns of :data:`PUBLIC_COLUMNS`: ``id`` and ``building_id`` are the public ids (the row ids
    stay internal)."""
    b = tables.buildings
    building = select(b.c.public_id).where(b.c.id == JOBS.c.building_id).scalar_subquery()
    renamed = {"id": JOBS.c.public_id.label("id"), "building_id": building.label("building_id")}
    return [renamed.get(name, JOBS.c[name]) for name in PUBLIC_COLUMNS]


def _insert_and_defer(connection: Connection, values: dict[str, Any]) -> RowRef:
    """Insert one jobs row and queue its task in the caller's transaction; returns the job's ids."""
    job_id, public_id = connection.execute(
        insert(JOBS).values(**values).returning(JOBS.c.id, JOBS.c.public_id)
    ).one()
    lock = queue.building_lock(values["organisation"], values["source_sha256"])
    queue_job_id = queue.defer_processing(connection, job_id, lock=lock)
    connection.execute(update(JOBS).where(JOBS.c.id == job_id).values(queue_job_id=queue_job_id))
    return RowRef(int(job_id), str(public_id))


def submit_processing(
    url: str,
    *,
    organisation: str,
    name: str,
    stored: StoredFile,
    filename: str | None,
    trajectory: StoredFile | None = None,
    params: dict[str, Any] | None = None,
    building_id: int | None = None,
) -> RowRef:
    """Record a processing job for ``stored`` and queue it, in ONE transaction; returns the job's row id
    and public id.

    A received (still private) ``stored`` or ``trajectory`` file is published to its shared,
    content-addressed name inside the transaction, under :func:`lock_uploads`, so a concurrent removal
    of the same content can never strand the new job.

    ``filename`` is client metadata only (kept verbatim, never used as a path). ``params`` is a partial
    :class:`~app.config.PipelineConfig` dict, validated here so a bad one is refused before anything is
    written.

    Raises
    ------
    InvalidConfig
        ``params`` names an unknown or out-of-limits parameter.
    DatabaseUnavailable
        The database cannot be reached (then neither the row nor the queue entry exists).
    """
    PipelineConfig.from_dict(params or {})
    with transaction(url) as connection:
        lock_uploads(connection, [f.sha256 for f in (stored, trajectory) if f is not None])
        stored = publish_upload(stored)
        trajectory = publish_upload(trajectory) if trajectory else None
        values = {
            "organisation": organisation,
            "name": name,
            "filename": filename,
            "source_sha256": stored.sha256,
            "source_path": str(stored.path),
            "source_bytes": stored.size_bytes,
            "trajectory_path": str(trajectory.path) if trajectory else None,
            "params": params or {},
            "building_id": building_id,
        }
        return _insert_and_defer(connection, values)


def _fresh_attempt() -> dict[str, Any]:
    """Column values that clear the progress and outcome of an earlier attempt."""
    return {
        "stage": None,
        "progress_pct": 0,
        "error_code": None,
        "error_message": None,
        "finished_at": None,
        "updated_at": func.now(),
    }


def _public(row: Any) -> dict[str, Any]:
    return {name: row._mapping[name] for name in PUBLIC_COLUMNS}


def _owned_job(public_id: str, organisation: str) -> Any:
    """The condition of the job of ``public_id`` in ``organisation``; a malformed id matches nothing (and
    never reaches the database as text: NUL and other odd characters are refused by PostgreSQL)."""
    wanted = public_id if is_job_id(public_id) else None  # NULL: matches no row
    return and_(JOBS.c.public_id == wanted, JOBS.c.organisation == organisation)


def get_job(url: str, job_id: str, organisation: str) -> dict[str, Any]:
    """The job resource (keys :data:`PUBLIC_COLUMNS`) of the job of public id ``job_id``.

    Raises
    ------
    NotFound
        A malformed id, or no such job in ``organisation`` (another organisation's job is reported the same
        way, with the same message).
    """
    with transaction(url) as connection:
        row = connection.execute(select(*_public_columns()).where(_owned_job(job_id, organisation))).first()
    if row is None:
        raise NotFound(NO_JOB)
    return _public(row)


def retry_job(url: str, job_id: str, organisation: str) -> dict[str, Any]:
    """Queue the failed job of public id ``job_id`` again (same stored file and parameters); returns the
    updated job resource.

    Raises
    ------
    NotFound
        A malformed id, or no such job in ``organisation``.
    Conflict
        The job is not in state ``failed``.
    """
    with transaction(url) as connection:
        owned = select(JOBS).where(_owned_job(job_id, organisation))
        row = connection.execute(owned.with_for_update()).first()
        if row is None:
            raise NotFound(NO_JOB)
        if row.state != "failed":
            raise Conflict(f"job {job_id} is {row.state}; only failed jobs can be retried")
        lock = queue.building_lock(row.organisation, row.source_sha256)
        queue_job_id = queue.defer_processing(connection, row.id, lock=lock)
        updated = connection.execute(
            update(JOBS)
            .where(JOBS.c.id == row.id)
            .values(state="queued", queue_job_id=queue_job_id, **_fresh_attempt())
            .returning(*_public_columns())
        ).one()
    return _public(updated)


def requeue_orphans(url: str) -> list[int]:
    """Queue again every job whose row is still queued or running while its queue entry has ended
    (failed, cancelled, aborted, or succeeded without the row recording it); returns their ids.

    This happens when the database went away while a worker recorded the outcome: procrastinate may use up
    its attempts on the outage itself, or finish the entry while the row's update was lost. Without this,
    such a job would never finish.
    """
    ended = text(
        "SELECT id FROM public.procrastinate_jobs "
        "WHERE status::text IN ('failed', 'cancelled', 'aborted', 'succeeded')"
    ).columns(column("id", BigInteger))
    requeued: list[int] = []
    with transaction(url) as connection:
        rows = connection.execute(
            select(JOBS.c.id, JOBS.c.organisation, JOBS.c.source_sha256)
            .where(JOBS.c.state.in_(ACTIVE_STATES), JOBS.c.queue_job_id.in_(ended))
            .with_for_update(of=JOBS, skip_locked=True)
        ).all()
        for row in rows:
            lock = queue.building_lock(row.organisation, row.source_sha256)
            queue_job_id = queue.defer_processing(connection, row.id, lock=lock)
            connection.execute(
                update(JOBS)
                .where(JOBS.c.id == row.id)
                .values(state="queued", queue_job_id=queue_job_id, **_fresh_attempt())
            )
            requeued.append(int(row.id))
    return requeued


# --- worker side ------------------------------------------------------------------------------------------


def start_attempt(url: str, job_id: int) -> dict[str, Any] | None:
    """Mark the job running (attempts + 1, progress reset); returns the full row, None if it is gone."""
    with transaction(url) as connection:
        row = connection.execute(
            update(JOBS)
            .where(JOBS.c.id == job_id)
            .values(state="running", attempts=JOBS.c.attempts + 1, started_at=func.now(), **_fresh_attempt())
            .returning(JOBS)
        ).first()
    return None if row is None else dict(row._mapping)


def set_progress(url: str, job_id: int, stage: str, progress_pct: float) -> None:
    """Record the stage that just started and the share of stages done (0..100)."""
    with transaction(url) as connection:
        connection.execute(
            update(JOBS)
            .where(JOBS.c.id == job_id)
            .values(stage=stage, progress_pct=min(max(progress_pct, 0.0), 100.0), updated_at=func.now())
        )


def finish_succeeded(url: str, job_id: int, building_id: int, source_path: str) -> None:
    """Job succeeded: link it to its building and record the building's stored source (one transaction)."""
    with transaction(url) as connection:
        connection.execute(
            update(JOBS)
            .where(JOBS.c.id == job_id)
            .values(
                state="succeeded",
                stage=None,
                progress_pct=100,
                building_id=building_id,
                finished_at=func.now(),
                updated_at=func.now(),
            )
        )
        connection.execute(
            update(tables.buildings)
            .where(tables.buildings.c.id == building_id)
            .values(source_path=source_path, updated_at=func.now())
        )


def finish_failed(url: str, job_id: int, code: str, message: str, *, final: bool = True) -> None:
    """Record an error; ``final=False`` leaves the job queued for the automatic retry that follows."""
    with transaction(url) as connection:
        connection.execute(
            update(JOBS)
            .where(JOBS.c.id == job_id)
            .values(
                state="failed" if final else "queued",
                error_code=code,
                error_message=message[:2000],
                finished_at=func.now() if final else None,
                updated_at=func.now(),
            )
        )


# --- batch ------------------------------------------------------------------------------------------------


def purge_finished(url: str, older_than_s: float) -> tuple[int, int]:
    """Delete finished jobs rows and finished queue entries older than ``older_than_s`` seconds.

    Returns (jobs rows deleted, procrastinate jobs deleted). Queue entries a remaining jobs row still points
    at are kept (a procrastinate trigger unlinks periodic schedules from deleted entries).
    """
    age = func.make_interval(0, 0, 0, 0, 0, 0, older_than_s)
    with transaction(url) as connection:
        removed = connection.execute(
            delete(JOBS)
            .where(JOBS.c.state.in_(FINISHED_STATES), JOBS.c.finished_at < func.now() - age)
            .returning(JOBS.c.id)
        ).all()
        queue_removed = connection.execute(
            text(
                """
                DELETE FROM public.procrastinate_jobs AS job
                 WHERE job.status IN ('succeeded', 'failed', 'cancelled', 'aborted')
                   AND NOT EXISTS (SELECT 1 FROM octonav.jobs j WHERE j.queue_job_id = job.id)
                   AND (SELECT max(e.at) FROM public.procrastinate_events e WHERE e.job_id = job.id)
                       < now() - make_interval(secs => :age_s)
                RETURNING job.id
                """
            ),
            {"age_s": older_than_s},
        ).all()
    return len(removed), len(queue_removed)


def lock_uploads(connection: Connection, sha256s: list[str]) -> None:
    """Hold, until the caller's transaction ends, the lock of each stored content (sorted: no deadlock).

    Publishing a file and recording the job that refers to it happen under this lock, and so does
    removing a file nothing refers to any more: the two can never interleave.
    """
    for sha256 in sorted(set(sha256s)):
        connection.execute(
            text("SELECT pg_advisory_xact_lock(hashtextextended(:key, 0))"),
            {"key": f"octonav.upload:{sha256}"},
        )


def _referencing_paths() -> Any:
    """The stored upload paths something still refers to: a building's source, or a job that may still
    read its files (any job but one that succeeded for a building since deleted)."""
    b = tables.buildings
    live_job = (JOBS.c.state != "succeeded") | JOBS.c.building_id.is_not(None)
    return union(
        select(JOBS.c.source_path.label("path")).where(live_job),
        select(JOBS.c.trajectory_path).where(live_job, JOBS.c.trajectory_path.is_not(None)),
        select(b.c.source_path).where(b.c.source_path.is_not(None)),
    )


def referenced_uploads(url: str) -> set[str]:
    """Paths of stored uploads that a job row or a building still refers to (source and trajectory)."""
    with transaction(url) as connection:
        return {str(path) for (path,) in connection.execute(_referencing_paths())}


def remove_unreferenced(
    connection: Connection, paths: list[Path], *, older_than_s: float = 0.0
) -> list[Path]:
    """Delete those stored uploads of ``paths`` that nothing refers to and that were last published more
    than ``older_than_s`` seconds ago; returns them.

    Runs under :func:`lock_uploads` of their contents, taken here in the caller's transaction: a job being
    submitted for the same content either committed its row first (the file stays) or publishes its file
    again after this transaction.
    """
    if not paths:
        return []
    lock_uploads(connection, [path.name.split(".")[0] for path in paths if not is_received(path)])
    referenced = {str(Path(path).resolve()) for (path,) in connection.execute(_referencing_paths())}
    cutoff = time.time() - older_than_s
    removed = []
    for path in paths:
        try:
            fresh = path.stat().st_mtime >= cutoff
        except FileNotFoundError:
            continue
        if not fresh and str(path.resolve()) not in referenced:
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def submit_reprocessing(url: str) -> list[int]:
    """Queue a job for every building flagged ``reprocess_requested`` that has a stored source and no
    active job; clears the flag in the same transaction. Returns the new job ids."""
    buildings = tables.buildings
    active = (
        select(JOBS.c.id)
        .where(JOBS.c.building_id == buildings.c.id, JOBS.c.state.in_(ACTIVE_STATES))
        .exists()
    )
    job_ids: list[int] = []
    with transaction(url) as connection:
        flagged = connection.execute(
            select(
                buildings.c.id,
                buildings.c.organisation,
                buildings.c.name,
                buildings.c.source_sha256,
                buildings.c.source_path,
            )
            .where(buildings.c.reprocess_requested, buildings.c.source_path.is_not(None), ~active)
            .with_for_update(skip_locked=True)
        ).all()
        for row in flagged:
            values = {
                "organisation": row.organisation,
                "name": row.name,
                "filename": None,
                "source_sha256": row.source_sha256,
                "source_path": row.source_path,
                "source_bytes": _file_size(row.source_path),
                "building_id": row.id,
            }
            job_ids.append(_insert_and_defer(connection, values).id)
        if flagged:
            connection.execute(
                update(buildings)
                .where(buildings.c.id.in_([row.id for row in flagged]))
                .values(reprocess_requested=False)
            )
    return job_ids


def _file_size(path: str) -> int:
    stored = Path(path)
    return stored.stat().st_size if stored.is_file() else 0


def request_reprocess(url: str, building_id: int) -> None:
    """Flag one building for the periodic re-process task."""
    with transaction(url) as connection:
        connection.execute(
            update(tables.buildings)
            .where(tables.buildings.c.id == building_id)
            .values(reprocess_requested=True)
        )

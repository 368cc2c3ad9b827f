"""A worker SIGKILLed mid-job: a new worker finishes the job and the building has the rows of a clean run."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import time
from pathlib import Path

import psycopg
import pytest
from jobs_support import building_counts, empty_queue, query, start_worker, wait_for, write_small_scan

from app import pipeline, storage, worker
from app.jobs import get_job, submit_processing

ORG = "acme"
#: stages by which the octree exists (killing there loses real work) but the job is not yet done
MID_JOB_STAGES = set(pipeline.STAGES[pipeline.STAGES.index("octree") : pipeline.STAGES.index("write")])
FAST_RECOVERY = ("--stalled-after", "2", "--recover-every", "1")


@pytest.fixture
def jobs_db(clean_db: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv(storage.DATA_DIR_ENV, str(tmp_path / "data"))
    empty_queue(clean_db)
    return clean_db


def stop(process: subprocess.Popen[bytes]) -> None:
    """End a worker this test started (its own process group: the LAZ decoder child goes with it)."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def queue_state(url: str, job_id: int) -> tuple[str, int]:
    return query(
        url,
        "SELECT q.status, q.attempts FROM procrastinate_jobs q JOIN octonav.jobs j ON j.queue_job_id = q.id "
        "WHERE j.id = %s",
        (job_id,),
    )[0]


@pytest.mark.slow
def test_sigkilled_worker_job_completes_on_a_new_worker_without_duplicates(
    jobs_db: str, tmp_path: Path
) -> None:
    scan = write_small_scan(tmp_path / "crash.laz")
    clean = pipeline.process(scan, None, database_url=jobs_db, name="clean", organisation="clean-run")
    assert clean.building_id is not None
    expected = building_counts(jobs_db, clean.building_id)
    assert expected["storeys"] == 2 and expected["stairs"] >= 1 and expected["graph_edges"] > 0

    stored = storage.store_file(scan, max_bytes=1 << 30)
    walk = storage.store_file(scan.with_suffix(".traj.las"), max_bytes=1 << 30)  # as the clean run found it
    submitted = submit_processing(
        jobs_db, organisation=ORG, name="crash", stored=stored, filename=scan.name, trajectory=walk
    )
    job_id = submitted.public_id
    data_dir, log = storage.data_root(), tmp_path / "worker.log"
    first = start_worker(jobs_db, data_dir, log, *FAST_RECOVERY)
    try:
        stage = wait_for(
            lambda: (s := get_job(jobs_db, job_id, ORG)["stage"]) in MID_JOB_STAGES and s,
            timeout_s=180,
            what="the job to reach the octree stage",
            poll_s=0.02,
        )
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    finally:
        stop(first)
    killed = get_job(jobs_db, job_id, ORG)
    assert killed["state"] == "running", f"killed at {stage}, log:\n{log.read_text()}"
    assert queue_state(jobs_db, submitted.id)[0] == "doing"  # procrastinate alone never picks it up again

    started = time.monotonic()
    second = start_worker(jobs_db, data_dir, log, *FAST_RECOVERY)
    try:
        wait_for(
            lambda: get_job(jobs_db, job_id, ORG)["state"] in ("succeeded", "failed"),
            timeout_s=180,
            what=f"the job to finish on the new worker; log:\n{log.read_text()}",
            poll_s=0.2,
        )
    finally:
        stop(second)
    print(f"killed at stage {stage!r}; recovered and finished in {time.monotonic() - started:.1f} s")

    done = get_job(jobs_db, job_id, ORG)
    assert done["state"] == "succeeded", log.read_text()
    assert done["attempts"] == 2 and done["error_code"] is None
    # procrastinate counts the recovery's retry and the finished run: one queue entry, two tries
    assert queue_state(jobs_db, submitted.id) == ("succeeded", 2)
    [(building_id,)] = query(
        jobs_db, "SELECT id FROM octonav.buildings WHERE public_id = %s", (done["building_id"],)
    )
    assert building_counts(jobs_db, building_id) == expected
    assert query(jobs_db, "SELECT count(*) FROM octonav.buildings WHERE organisation = %s", (ORG,))[0][0] == 1
    outputs = storage.building_dir(building_id)
    assert (outputs / "labelled.laz").is_file()
    assert not list(outputs.parent.glob(".job-*"))  # the killed attempt's staging folder was replaced


def test_recovery_task_requeues_only_jobs_of_dead_workers(jobs_db: str) -> None:
    """Hand-made queue state: one job held by a worker whose heartbeat stopped, one by a live worker."""
    # different content: jobs on one building share a lock, and only one of them may be "doing"
    dead_job, live_job = (
        submit_processing(
            jobs_db,
            organisation=ORG,
            name=name,
            filename=None,
            stored=storage.store_stream([b"LASF" + name.encode()], max_bytes=10_000),
        ).id
        for name in ("dead", "live")
    )
    with psycopg.connect(jobs_db, autocommit=True) as conn:
        dead, live = (
            conn.execute("SELECT procrastinate_register_worker_v1()").fetchall()[0][0] for _ in "ab"
        )
        conn.execute(
            "UPDATE procrastinate_workers SET last_heartbeat = now() - interval '1 hour' WHERE id = %s",
            (dead,),
        )
        for job_id, worker_id in ((dead_job, dead), (live_job, live)):
            conn.execute(
                "UPDATE procrastinate_jobs SET status = 'doing', worker_id = %s "
                "WHERE id = (SELECT queue_job_id FROM octonav.jobs WHERE id = %s)",
                (worker_id, job_id),
            )
    app = worker.create_app(jobs_db, worker.WorkerSettings(stalled_after_s=60))

    async def recover() -> int:
        async with app.open_async():
            return await app.tasks["octonav.recover_stalled"](timestamp=0)

    assert asyncio.run(recover()) == 1
    assert queue_state(jobs_db, dead_job) == ("todo", 1)
    assert queue_state(jobs_db, live_job) == ("doing", 0)
    periodic = {p.task.name: p.cron for p in app.periodic_registry.periodic_tasks.values()}
    assert periodic == {
        "octonav.recover_stalled": worker.cron_every(30),
        "octonav.purge_jobs": worker.cron_every(3600),
        "octonav.reprocess_flagged": worker.cron_every(60),
    }

"""Job submission, state transitions, retry and the batch tasks against the real database."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from jobs_support import building_counts, empty_queue, query, write_small_scan
from typer.testing import CliRunner

from app import pipeline, storage, worker
from app.errors import Conflict, InvalidConfig, NotFound
from app.jobs import get_job, queue, repository, retry_job, submit_processing
from app.jobs.cli import register

ORG = "acme"


@pytest.fixture
def jobs_db(clean_db: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv(storage.DATA_DIR_ENV, str(tmp_path / "data"))
    empty_queue(clean_db)
    return clean_db


@pytest.fixture(scope="module")
def scan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_small_scan(tmp_path_factory.mktemp("scan") / "small.laz")


def store(path: Path) -> storage.StoredFile:
    return storage.store_file(path, max_bytes=1 << 30)


def garbage_upload() -> storage.StoredFile:
    """Passes the ``LASF`` sniff but is no point cloud (the worker must reject it)."""
    return storage.store_stream([b"LASF" + bytes(400)], max_bytes=10_000)


def queue_rows(url: str) -> list[tuple]:
    return query(
        url, "SELECT id, status, task_name, queue_name, args, lock FROM procrastinate_jobs ORDER BY id"
    )


def test_submit_records_the_job_and_queues_it(jobs_db: str) -> None:
    stored = garbage_upload()
    submitted = submit_processing(
        jobs_db, organisation=ORG, name="b", stored=stored, filename="../../etc/passwd"
    )
    job = get_job(jobs_db, submitted.public_id, ORG)
    assert set(job) == set(repository.PUBLIC_COLUMNS) and job["id"] == submitted.public_id
    assert job["state"] == "queued" and job["attempts"] == 0 and job["filename"] == "../../etc/passwd"
    [(queue_id, status, task, queue_name, args, lock)] = queue_rows(jobs_db)
    assert (status, task, queue_name, args) == (
        "todo",
        queue.PROCESS_TASK,
        queue.PROCESS_QUEUE,
        {"job_id": submitted.id},  # the queue carries the row id
    )
    assert lock == queue.building_lock(ORG, stored.sha256)
    assert query(jobs_db, "SELECT queue_job_id, source_path FROM octonav.jobs")[0] == (
        queue_id,
        str(stored.path),
    )


def test_failing_defer_leaves_no_job_row(jobs_db: str, monkeypatch: pytest.MonkeyPatch) -> None:
    real_defer = queue.defer_processing

    def defer_then_crash(*args, **kwargs):
        real_defer(*args, **kwargs)  # the queue entry exists in the transaction ...
        raise ConnectionError("connection lost")  # ... and must vanish with the row

    monkeypatch.setattr(queue, "defer_processing", defer_then_crash)
    with pytest.raises(ConnectionError):
        submit_processing(jobs_db, organisation=ORG, name="b", stored=garbage_upload(), filename=None)
    assert query(jobs_db, "SELECT count(*) FROM octonav.jobs")[0][0] == 0
    assert queue_rows(jobs_db) == []


def test_invalid_params_are_refused_before_anything_is_written(jobs_db: str) -> None:
    with pytest.raises(InvalidConfig):
        submit_processing(
            jobs_db,
            organisation=ORG,
            name="b",
            stored=garbage_upload(),
            filename=None,
            params={"octree": {"no_such_parameter": 1}},
        )
    assert query(jobs_db, "SELECT count(*) FROM octonav.jobs")[0][0] == 0


def test_another_organisations_job_is_not_found(jobs_db: str) -> None:
    job_id = submit_processing(
        jobs_db, organisation=ORG, name="b", stored=garbage_upload(), filename=None
    ).public_id
    with pytest.raises(NotFound):
        get_job(jobs_db, job_id, "other")
    with pytest.raises(NotFound):
        retry_job(jobs_db, job_id, "other")


def test_bad_input_fails_with_its_code_and_can_be_retried(jobs_db: str) -> None:
    submitted = submit_processing(jobs_db, organisation=ORG, name="b", stored=garbage_upload(), filename=None)
    job_id = submitted.public_id
    with pytest.raises(Conflict):
        retry_job(jobs_db, job_id, ORG)  # still queued
    assert worker.run_job(jobs_db, submitted.id) == "failed"
    job = get_job(jobs_db, job_id, ORG)
    assert job["state"] == "failed" and job["error_code"] == "invalid_point_cloud"
    assert job["error_message"] and job["finished_at"] is not None and job["attempts"] == 1
    assert not list((storage.data_root() / "buildings").glob(".job-*"))  # no staging left behind

    retried = retry_job(jobs_db, job_id, ORG)
    assert retried["state"] == "queued" and retried["error_code"] is None and retried["finished_at"] is None
    assert [row[1] for row in queue_rows(jobs_db)] == ["todo", "todo"]  # a second queue entry
    assert worker.run_job(jobs_db, submitted.id) == "failed"
    assert get_job(jobs_db, job_id, ORG)["attempts"] == 2


def test_unexpected_error_is_retriable_until_the_last_attempt(
    jobs_db: str, scan: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args, **kwargs):
        raise MemoryError("out of memory")

    monkeypatch.setattr(pipeline, "process", broken)
    submitted = submit_processing(jobs_db, organisation=ORG, name="b", stored=store(scan), filename=None)
    with pytest.raises(MemoryError):
        worker.run_job(jobs_db, submitted.id, final_attempt=False)
    job = get_job(jobs_db, submitted.public_id, ORG)
    assert (job["state"], job["error_code"]) == ("queued", worker.INTERNAL_ERROR)
    assert worker.run_job(jobs_db, submitted.id, final_attempt=True) == "failed"
    job = get_job(jobs_db, submitted.public_id, ORG)
    assert job["state"] == "failed" and "MemoryError: out of memory" in job["error_message"]


@pytest.mark.slow
def test_worker_runs_a_job_with_progress_into_the_row(
    jobs_db: str, scan: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[tuple[str, float]] = []
    real_progress = repository.set_progress

    def recording(url: str, job_id: int, stage: str, pct: float) -> None:
        real_progress(url, job_id, stage, pct)
        seen.append(query(url, "SELECT stage, progress_pct FROM octonav.jobs WHERE id = %s", (job_id,))[0])

    monkeypatch.setattr(repository, "set_progress", recording)
    stored = store(scan)
    job_id = submit_processing(
        jobs_db, organisation=ORG, name="small", stored=stored, filename="small.laz"
    ).public_id
    worker.create_app(jobs_db).run_worker(
        queues=[queue.PROCESS_QUEUE], wait=False, install_signal_handlers=False
    )

    job = get_job(jobs_db, job_id, ORG)
    assert job["state"] == "succeeded" and job["progress_pct"] == 100 and job["attempts"] == 1
    main_stages = [stage for stage, _ in seen if stage in pipeline.STAGES]
    assert main_stages == list(pipeline.STAGES)
    percents = [pct for _, pct in seen]
    assert percents == sorted(percents) and percents[0] == 0 and 80 < percents[-1] < 100
    building_public_id = job["building_id"]
    [(building_id,)] = query(
        jobs_db, "SELECT id FROM octonav.buildings WHERE public_id = %s", (building_public_id,)
    )
    assert query(
        jobs_db, "SELECT source_path, source_sha256 FROM octonav.buildings WHERE id = %s", (building_id,)
    )[0] == (str(stored.path.parent / f"{stored.sha256}.laz"), stored.sha256)  # published with its job
    outputs = storage.building_dir(building_id)
    assert {"labelled.laz", "summary.json", pipeline.GRAPH_FILE} <= {p.name for p in outputs.iterdir()}
    assert [row[1] for row in queue_rows(jobs_db) if row[3] == queue.PROCESS_QUEUE] == ["succeeded"]

    # re-processing a flagged building replaces its rows: same building, same counts, no duplicates
    before = building_counts(jobs_db, building_id)
    repository.request_reprocess(jobs_db, building_id)
    [again] = repository.submit_reprocessing(jobs_db)
    assert repository.submit_reprocessing(jobs_db) == []  # flag cleared, job active: nothing twice
    assert worker.run_job(jobs_db, again) == "succeeded"
    [(again_public_id,)] = query(jobs_db, "SELECT public_id FROM octonav.jobs WHERE id = %s", (again,))
    assert get_job(jobs_db, again_public_id, ORG)["building_id"] == building_public_id
    assert building_counts(jobs_db, building_id) == before
    assert query(jobs_db, "SELECT count(*), bool_or(reprocess_requested) FROM octonav.buildings")[0] == (
        1,
        False,
    )


def test_purge_removes_only_old_finished_jobs(jobs_db: str) -> None:
    finished = submit_processing(jobs_db, organisation=ORG, name="a", stored=garbage_upload(), filename=None)
    waiting = submit_processing(jobs_db, organisation=ORG, name="b", stored=garbage_upload(), filename=None)
    worker.run_job(jobs_db, finished.id)
    assert repository.purge_finished(jobs_db, older_than_s=3600) == (0, 0)
    removed_jobs, _ = repository.purge_finished(jobs_db, older_than_s=0)
    assert removed_jobs == 1
    assert [row[0] for row in query(jobs_db, "SELECT id FROM octonav.jobs")] == [waiting.id]


def test_purge_removes_only_old_uploads_nothing_refers_to(jobs_db: str) -> None:
    import os

    from app.jobs.batch import purge_orphan_uploads

    queued = garbage_upload()
    submit_processing(jobs_db, organisation=ORG, name="kept", stored=queued, filename=None)
    orphan = storage.store_stream([b"LASF" + bytes(401)], max_bytes=10_000)  # stored, never submitted
    fresh = storage.store_stream([b"LASF" + bytes(402)], max_bytes=10_000)  # being submitted right now
    an_hour_ago = orphan.path.stat().st_mtime - 7200
    for path in (queued.path, orphan.path):
        os.utime(path, (an_hour_ago, an_hour_ago))
    assert purge_orphan_uploads(jobs_db, older_than_s=3600) == [orphan.path]
    assert queued.path.exists() and fresh.path.exists() and not orphan.path.exists()


def test_cron_expressions_for_intervals() -> None:
    assert worker.cron_every(1) == "* * * * * */1"
    assert worker.cron_every(300) == "*/5 * * * *"


def test_worker_settings_from_env_and_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OCTONAV_WORKER_STALLED_AFTER_S", "4.5")
    monkeypatch.setenv("OCTONAV_WORKER_PURGE_EVERY_S", "7")
    settings = worker.WorkerSettings.from_env(purge_every_s=9, recover_every_s=None)
    assert (settings.stalled_after_s, settings.purge_every_s, settings.recover_every_s) == (4.5, 9, 30)
    assert settings.heartbeat_s == 1.5
    with pytest.raises(InvalidConfig):
        worker.WorkerSettings(recover_every_s=0)
    monkeypatch.setenv("OCTONAV_WORKER_MAX_ATTEMPTS", "three")
    with pytest.raises(InvalidConfig):
        worker.WorkerSettings.from_env()


def cli() -> typer.Typer:
    app = typer.Typer()
    register(app)
    return app


def test_process_dir_queues_point_clouds_and_skips_the_rest(jobs_db: str, scan: Path, tmp_path: Path) -> None:
    folder = tmp_path / "incoming"
    folder.mkdir()
    (folder / "building.laz").write_bytes(scan.read_bytes())
    (folder / "building.traj.las").write_bytes(scan.with_name("small.traj.las").read_bytes())
    (folder / "notes.las").write_text("not a point cloud")
    (folder / "readme.txt").write_text("ignored: not .las/.laz")
    result = CliRunner().invoke(cli(), ["process-dir", str(folder), "--org", ORG, "--db", jobs_db])
    assert result.exit_code == 0, result.output
    assert "skipping notes.las" in result.output and "1 job(s) queued" in result.output
    [(name, filename, source_path, trajectory_path)] = query(
        jobs_db, "SELECT name, filename, source_path, trajectory_path FROM octonav.jobs"
    )
    assert (name, filename) == ("building", "building.laz")
    assert Path(source_path).parent == storage.data_root() / "uploads"
    assert (
        trajectory_path
        and Path(trajectory_path).read_bytes() == scan.with_name("small.traj.las").read_bytes()
    )
    assert len(queue_rows(jobs_db)) == 1


def test_process_dir_on_a_missing_folder_exits_2(jobs_db: str, tmp_path: Path) -> None:
    result = CliRunner().invoke(cli(), ["process-dir", str(tmp_path / "nope"), "--db", jobs_db])
    assert result.exit_code == 2
    assert "no such directory" in result.output


def test_a_job_whose_queue_entry_ended_during_an_outage_is_queued_again(jobs_db: str) -> None:
    job_id = submit_processing(
        jobs_db, organisation=ORG, name="orphan", stored=garbage_upload(), filename=None
    ).id
    finished = submit_processing(
        jobs_db,
        organisation=ORG,
        name="done",
        stored=storage.store_stream([b"LASF" + bytes(403)], max_bytes=10_000),
        filename=None,
    ).id
    (old_queue_id,) = query(jobs_db, "SELECT queue_job_id FROM octonav.jobs WHERE id = %s", (job_id,))[0]
    # the database went away while the worker recorded the outcome: the queue gave up, the row did not move
    query(
        jobs_db, "UPDATE procrastinate_jobs SET status = 'failed' WHERE id = %s RETURNING id", (old_queue_id,)
    )
    query(jobs_db, "UPDATE octonav.jobs SET state = 'running' WHERE id = %s RETURNING id", (job_id,))
    query(jobs_db, "UPDATE octonav.jobs SET state = 'failed' WHERE id = %s RETURNING id", (finished,))
    assert repository.requeue_orphans(jobs_db) == [job_id]
    state, new_queue_id = query(
        jobs_db, "SELECT state, queue_job_id FROM octonav.jobs WHERE id = %s", (job_id,)
    )[0]
    assert state == "queued" and new_queue_id != old_queue_id
    assert query(jobs_db, "SELECT status FROM procrastinate_jobs WHERE id = %s", (new_queue_id,))[0] == (
        "todo",
    )
    assert repository.requeue_orphans(jobs_db) == []

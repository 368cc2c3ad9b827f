"""``octonav worker`` and ``octonav process-dir``: thin commands over app.worker and app.jobs."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from app.cli_support import DbOption, fail, resolve_db
from app.errors import NotFound, OctonavError


def worker(
    db: DbOption = None,
    concurrency: Annotated[int, typer.Option(min=1, help="jobs run at the same time by this worker")] = 1,
    stalled_after: Annotated[
        float | None, typer.Option(help="seconds without heartbeat after which a worker's jobs are retried")
    ] = None,
    recover_every: Annotated[int | None, typer.Option(help="seconds between stalled-job scans")] = None,
    purge_every: Annotated[int | None, typer.Option(help="seconds between purges of old jobs")] = None,
    purge_after: Annotated[
        float | None, typer.Option(help="age in seconds of finished jobs to purge")
    ] = None,
    reprocess_every: Annotated[
        int | None, typer.Option(help="seconds between scans for buildings flagged for re-processing")
    ] = None,
    name: Annotated[str | None, typer.Option(help="worker name shown in procrastinate's tables")] = None,
) -> None:
    """Run a processing worker until Ctrl-C (settings also from $OCTONAV_WORKER_<SETTING>)."""
    import logging

    from app.worker import WorkerSettings, run_worker

    try:
        settings = WorkerSettings.from_env(
            stalled_after_s=stalled_after,
            recover_every_s=recover_every,
            purge_every_s=purge_every,
            purge_after_s=purge_after,
            reprocess_every_s=reprocess_every,
        )
        url = resolve_db(db)
    except OctonavError as error:
        fail(error)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    run_worker(url, concurrency=concurrency, settings=settings, name=name)


def process_dir(
    directory: Annotated[Path, typer.Argument(help="folder with .las/.laz files")],
    org: Annotated[str, typer.Option("--org", help="organisation that owns the buildings")] = "default",
    db: DbOption = None,
) -> None:
    """Queue one processing job per LAS/LAZ file in DIR (run 'octonav worker' to process them)."""
    from app.jobs.batch import queue_directory

    def skipped(path: Path, reason: str) -> None:
        print(f"skipping {path.name}: {reason}", file=sys.stderr)

    try:
        if not directory.is_dir():
            raise NotFound(f"{directory}: no such directory")
        queued = queue_directory(resolve_db(db), directory, organisation=org, on_skip=skipped)
    except OctonavError as error:
        fail(error)
    for item in queued:
        print(f"job {item.job_id}: {item.path.name}")
    print(f"{len(queued)} job(s) queued")


def register(app: typer.Typer) -> None:
    """Add ``worker`` and ``process-dir`` to the octonav command line."""
    app.command("worker")(worker)
    app.command("process-dir")(process_dir)

"""Queueing a folder of point clouds (``octonav process-dir``); removing uploads nothing refers to."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from app.config import IngestConfig
from app.db.connection import transaction
from app.errors import InvalidPointCloud, NotFound
from app.io import header, trajectory
from app.jobs.repository import remove_unreferenced, submit_processing
from app.storage import store_file, uploads_dir

#: byte limit for files queued from a local folder (the API's upload limit does not apply)
LOCAL_MAX_BYTES = 1 << 40


@dataclass(frozen=True)
class QueuedFile:
    path: Path
    job_id: int


def point_cloud_files(directory: Path) -> list[Path]:
    """The ``.las``/``.laz`` files directly in ``directory`` (sorted), without trajectory files.

    Raises
    ------
    NotFound
        ``directory`` is not an existing folder.
    """
    if not directory.is_dir():
        raise NotFound(f"{directory}: no such directory")
    return sorted(
        path
        for path in directory.iterdir()
        if path.is_file()
        and path.suffix.lower() in trajectory.POINT_CLOUD_SUFFIXES
        and not path.stem.endswith(trajectory.TRAJECTORY_SUFFIX)
    )


def queue_directory(
    url: str,
    directory: Path,
    *,
    organisation: str,
    on_skip: Callable[[Path, str], None] = lambda path, reason: None,
) -> list[QueuedFile]:
    """Store every point cloud of ``directory`` (content-addressed) and queue one job each.

    A trajectory beside a cloud (``NAME.traj.las``) is stored and attached to its job. Files that are not
    valid LAS/LAZ (by content, not by name) are skipped and reported through ``on_skip(path, reason)``.
    """
    ingest = IngestConfig()
    queued: list[QueuedFile] = []
    for path in point_cloud_files(directory):
        try:
            header.validate_header(path, ingest)
            traj_path = trajectory.find_trajectory(path)
            stored = store_file(path, max_bytes=LOCAL_MAX_BYTES)
            stored_traj = store_file(traj_path, max_bytes=LOCAL_MAX_BYTES) if traj_path else None
        except InvalidPointCloud as error:
            on_skip(path, str(error))
            continue
        job = submit_processing(
            url,
            organisation=organisation,
            name=path.stem,
            stored=stored,
            filename=path.name,
            trajectory=stored_traj,
        )
        queued.append(QueuedFile(path=path, job_id=job.id))
    return queued


def purge_orphan_uploads(url: str, older_than_s: float) -> list[Path]:
    """Delete stored uploads older than ``older_than_s`` seconds that no job or building refers to.

    Such files are left by an upload whose job could not be queued (the database went away between storing
    and submitting), by jobs purged after they failed and by a request that died while receiving. The age
    guard keeps an upload that is being received right now. Returns the files removed.
    """
    with transaction(url) as connection:
        return remove_unreferenced(
            connection,
            [path for path in uploads_dir().iterdir() if path.is_file()],
            older_than_s=older_than_s,
        )

"""Content-addressed storage of uploads and the output folder of each building.

Layout under :func:`data_root`::

    uploads/<sha256>.las | .laz    one file per distinct content, named only from its hash and header,
                                   shared by every job and building of that content (any organisation)
    uploads/.upload-*.part         a file being received and checked, private to its request
    buildings/<id>/                labelled.laz, summary.json, graph.npz of building ``id``

A user-supplied file name never becomes part of a path: it is kept as job metadata only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from app.errors import PayloadTooLarge, UnsupportedMediaType
from app.io.header import LAZ_FORMAT_BIT

DATA_DIR_ENV = "OCTONAV_DATA_DIR"
_PROJECT_ROOT = Path(__file__).resolve().parents[1]
LAS_SIGNATURE = b"LASF"
#: byte offset of "Point Data Format ID" in the public header block (same in every LAS version)
POINT_FORMAT_OFFSET = 104
UPLOADS = "uploads"
BUILDINGS = "buildings"
#: name prefix of a received upload that is still private to its request
RECEIVING_PREFIX = ".upload-"


@dataclass(frozen=True)
class StoredFile:
    """One stored upload: its content hash, where it lives and how big it is."""

    sha256: str
    path: Path
    size_bytes: int


def data_root() -> Path:
    """``$OCTONAV_DATA_DIR`` if set, else ``<project root>/.octonav-data`` (not created here)."""
    explicit = os.environ.get(DATA_DIR_ENV)
    return Path(explicit) if explicit else _PROJECT_ROOT / ".octonav-data"


def uploads_dir() -> Path:
    """``<root>/uploads/``, created if missing."""
    path = data_root() / UPLOADS
    path.mkdir(parents=True, exist_ok=True)
    return path


def building_dir(building_id: int) -> Path:
    """``<root>/buildings/<id>/`` (not created here): the processing outputs of one building."""
    return data_root() / BUILDINGS / str(int(building_id))


def staging_dir(job_id: int) -> Path:
    """``<root>/buildings/.job-<id>/``, emptied: where a job writes outputs before they are published."""
    path = data_root() / BUILDINGS / f".job-{int(job_id)}"
    discard_dir(path)
    return path


def discard_dir(path: Path) -> None:
    """Remove ``path`` and everything under it, if it exists."""
    shutil.rmtree(path, ignore_errors=True)


def publish_building_dir(staging: Path, building_id: int) -> Path:
    """Move a finished ``staging`` folder to :func:`building_dir` ``(building_id)``, replacing old outputs.

    The old folder is renamed away first, so readers see either all old or all new files.
    """
    target = building_dir(building_id)
    target.parent.mkdir(parents=True, exist_ok=True)
    retired = target.with_name(f".old-{target.name}-{os.getpid()}")
    discard_dir(retired)
    if target.exists():
        os.replace(target, retired)
    os.replace(staging, target)
    discard_dir(retired)
    return target


def _extension(head: bytes) -> str:
    """``.laz`` when bit 7 of the point format id is set, else ``.las`` (``head`` may be short)."""
    if len(head) > POINT_FORMAT_OFFSET and head[POINT_FORMAT_OFFSET] & LAZ_FORMAT_BIT:
        return ".laz"
    return ".las"


def receive_stream(chunks: Iterable[bytes], *, max_bytes: int) -> StoredFile:
    """Stream ``chunks`` to a private temporary file under ``<root>/uploads/`` while hashing.

    The file belongs to this request alone until :func:`publish_upload` gives it its content-addressed
    name, so a check that fails may delete it without touching a file another job refers to. The whole
    file is never held in memory.

    Raises
    ------
    PayloadTooLarge
        More than ``max_bytes`` bytes arrived (nothing is kept).
    UnsupportedMediaType
        The first bytes are not ``LASF`` (nothing is kept).
    """
    target_dir = uploads_dir()
    digest = hashlib.sha256()
    size = 0
    head = b""
    handle, temp_name = tempfile.mkstemp(dir=target_dir, prefix=RECEIVING_PREFIX, suffix=".part")
    temp = Path(temp_name)
    try:
        with os.fdopen(handle, "wb") as out:
            for chunk in chunks:
                if not chunk:
                    continue
                size += len(chunk)
                if size > max_bytes:
                    raise PayloadTooLarge(f"upload exceeds the limit of {max_bytes} bytes")
                if len(head) <= POINT_FORMAT_OFFSET:
                    head += chunk[: POINT_FORMAT_OFFSET + 1 - len(head)]
                    # reject as soon as the signature is known, before the rest is written
                    if len(head) >= len(LAS_SIGNATURE) and not head.startswith(LAS_SIGNATURE):
                        raise UnsupportedMediaType("not a LAS/LAZ file: the first bytes are not 'LASF'")
                digest.update(chunk)
                out.write(chunk)
        if not head.startswith(LAS_SIGNATURE):
            raise UnsupportedMediaType("not a LAS/LAZ file: the first bytes are not 'LASF'")
        return StoredFile(sha256=digest.hexdigest(), path=temp, size_bytes=size)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def stored_path(sha256: str, head: bytes) -> Path:
    """``<root>/uploads/<sha256>.las|.laz``: the shared name of one content."""
    return uploads_dir() / f"{sha256}{_extension(head)}"


def is_received(path: Path) -> bool:
    """Whether ``path`` is a received upload still private to its request (not yet published)."""
    return path.name.startswith(RECEIVING_PREFIX)


def publish_upload(stored: StoredFile) -> StoredFile:
    """Give a received file its content-addressed name; a published one is returned as it is.

    Identical content uploaded twice shares one file: the rename replaces it atomically with the same bytes
    (a reader holding it open keeps its copy) and refreshes its modification time, which the orphan purge
    reads. Callers serialise this with the removal of unreferenced files
    (:func:`app.jobs.repository.lock_uploads`), so a file is never removed between publishing and the
    job row that refers to it.
    """
    if not is_received(stored.path):
        return stored
    with open(stored.path, "rb") as received:
        head = received.read(POINT_FORMAT_OFFSET + 1)
    final = stored_path(stored.sha256, head)
    os.replace(stored.path, final)
    return dataclasses.replace(stored, path=final)


def discard_received(stored: StoredFile | None) -> None:
    """Delete a received file that was never published (a published one may be shared: it stays)."""
    if stored is not None and is_received(stored.path):
        stored.path.unlink(missing_ok=True)


def store_stream(chunks: Iterable[bytes], *, max_bytes: int) -> StoredFile:
    """:func:`receive_stream` then :func:`publish_upload`: ``<root>/uploads/<sha256>.las|.laz``."""
    return publish_upload(receive_stream(chunks, max_bytes=max_bytes))


def redact_paths(message: str, names: dict[str, str] | None = None) -> str:
    """``message`` without server paths: each path of ``names`` becomes its name (``{path: "the upload"}``),
    anything else under :func:`data_root` becomes ``"a stored file"``."""
    for path, name in (names or {}).items():
        message = message.replace(path, name)
    root = re.escape(str(data_root()))
    return re.sub(rf"{root}(/[^\s'\",:;)]*)?", "a stored file", message)


def store_file(path: Path, *, max_bytes: int, chunk_bytes: int = 1 << 20) -> StoredFile:
    """:func:`receive_stream` over the content of a local file (``octonav process-dir``); the job
    submission publishes it."""

    def chunks() -> Iterable[bytes]:
        with open(path, "rb") as source:
            while block := source.read(chunk_bytes):
                yield block

    return receive_stream(chunks(), max_bytes=max_bytes)

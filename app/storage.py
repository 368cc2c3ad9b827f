"""Content-addressed storage of uploads and the output folder of each building.

Layout under :func:`data_root`::

    uploads/<sha256>.las | .laz    one file per distinct content, named only from its hash and header
    buildings/<id>/                labelled.laz, summary.json, graph.npz of building ``id``

A user-supplied file name never becomes part of a path: it is kept as job metadata only.
"""

from __future__ import annotations

import hashlib
import os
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


def store_stream(chunks: Iterable[bytes], *, max_bytes: int) -> StoredFile:
    """Stream ``chunks`` to ``<root>/uploads/<sha256>.las|.laz`` while hashing; never holds the whole file.

    The name comes from the content hash and the extension from the header's compressed bit. Storing the
    same content twice yields the same path (the second copy is discarded).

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
    handle, temp_name = tempfile.mkstemp(dir=target_dir, prefix=".upload-", suffix=".part")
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
        sha256 = digest.hexdigest()
        final = target_dir / f"{sha256}{_extension(head)}"
        # atomic on one file system; an identical earlier upload is simply replaced by the same bytes
        os.replace(temp, final)
        return StoredFile(sha256=sha256, path=final, size_bytes=size)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def store_file(path: Path, *, max_bytes: int, chunk_bytes: int = 1 << 20) -> StoredFile:
    """:func:`store_stream` over the content of a local file (``octonav process-dir``)."""

    def chunks() -> Iterable[bytes]:
        with open(path, "rb") as source:
            while block := source.read(chunk_bytes):
                yield block

    return store_stream(chunks(), max_bytes=max_bytes)

"""Reading LAS/LAZ point clouds: validated header, bounded-memory chunked decode, checked coordinates.

Uncompressed LAS is decoded in this process once :func:`~app.io.header.validate_header` has proven that
every record lies inside the file. LAZ is decoded in a limited child process (:mod:`app.io.laz_sandbox`)
that streams float64 coordinates through a pipe straight into this process's array.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import laspy
import numpy as np

from app.config import IngestConfig
from app.errors import InvalidPointCloud
from app.io.header import AXES, LasHeaderInfo, check_extent, validate_header
from app.io.laz_sandbox import decode_xyz_sandboxed

#: lazrs decodes LAZ chunks on all cores when the parallel backend is there, else on one
LAZ_BACKENDS = tuple(b for b in (laspy.LazBackend.LazrsParallel, laspy.LazBackend.Lazrs) if b.is_available())


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A validated point cloud.

    Attributes
    ----------
    xyz : ndarray of float64, shape (n, 3)
        Input coordinates (scale and offset applied), in file order.
    header : LasHeaderInfo
        The validated header.
    sha256 : str
        Hex SHA-256 of the file's bytes.
    """

    xyz: np.ndarray
    header: LasHeaderInfo
    sha256: str


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file, read in blocks."""
    with Path(path).open("rb") as stream:
        return hashlib.file_digest(stream, "sha256").hexdigest()


@contextmanager
def reading_errors(path: Path) -> Iterator[None]:
    """Turn the errors laspy raises on a malformed file into one-line :class:`InvalidPointCloud`."""
    try:
        yield
    except InvalidPointCloud:
        raise
    # UnicodeDecodeError (a non-UTF-8 VLR user id) is a ValueError
    except (laspy.errors.LaspyException, ValueError, EOFError, OSError, struct.error) as error:
        message = str(error).replace("\n", " ")
        raise InvalidPointCloud(f"{path}: could not be read ({type(error).__name__}: {message})") from error


def _xyz_blocks(path: Path, chunk_points: int) -> Iterator[np.ndarray]:
    """Yield (k, 3) float64 blocks of scaled coordinates, at most ``chunk_points`` rows each."""
    with laspy.open(path, laz_backend=LAZ_BACKENDS) as reader:
        scales, offsets = reader.header.scales, reader.header.offsets
        for chunk in reader.chunk_iterator(chunk_points):
            block = np.empty((len(chunk), 3), dtype=np.float64)
            # overflow to inf is reported by check_points, with the file name, not as a warning
            with np.errstate(over="ignore", invalid="ignore"):
                for axis, name in enumerate(AXES.upper()):
                    # same arithmetic as laspy's scaled view (X * scale + offset), without temporaries
                    np.multiply(chunk[name], scales[axis], out=block[:, axis])
                    block[:, axis] += offsets[axis]
            yield block


def decode_xyz_to_stream(source: Path, out: BinaryIO, chunk_points: int) -> int:
    """Write the scaled coordinates of ``source`` to ``out`` as raw float64 x, y, z; return points written.

    This runs inside the LAZ sandbox child, ``out`` being the pipe the parent reads into its array.
    """
    points_written = 0
    for block in _xyz_blocks(source, chunk_points):
        out.write(block.data.cast("B"))
        points_written += len(block)
    out.flush()
    return points_written


def _decode_in_process(path: Path, header: LasHeaderInfo, chunk_points: int) -> np.ndarray:
    xyz = np.empty((header.point_count, 3), dtype=np.float64)
    points_read = 0
    with reading_errors(path):
        # laspy never yields more than the header's count, so the slices always fit
        for block in _xyz_blocks(path, chunk_points):
            xyz[points_read:points_read + len(block)] = block
            points_read += len(block)
    return xyz[:points_read]


def check_points(path: Path, xyz: np.ndarray, header: LasHeaderInfo, cfg: IngestConfig,
                 min_z_extent_m: float) -> None:
    """Check decoded coordinates against the header and the ingest limits.

    Parameters
    ----------
    xyz : ndarray of float64, shape (n, 3)
        Decoded coordinates.
    header : LasHeaderInfo
        The header they were decoded under.

    Raises
    ------
    InvalidPointCloud
        Fewer points than the header claims, non-finite coordinates, points outside the header bounds by
        more than one scale step, or a data extent beyond the limits.
    """
    if len(xyz) != header.point_count:
        raise InvalidPointCloud(f"{path}: read {len(xyz)} points but the header claims {header.point_count}")
    # column by column: three times faster than reducing the (n, 3) array along axis 0
    mins = np.array([xyz[:, axis].min() for axis in range(3)])
    maxs = np.array([xyz[:, axis].max() for axis in range(3)])
    # min and max propagate NaN and reach +-inf, so finite bounds prove every coordinate finite
    if not (np.isfinite(mins).all() and np.isfinite(maxs).all()):
        bad = int(np.count_nonzero(~np.isfinite(xyz).all(axis=1)))
        raise InvalidPointCloud(f"{path}: {bad} points have non-finite coordinates "
                                "(scale or offset overflow)")
    # one scale step: writers round the bounds they store; a little relative slack for float64 rounding
    tolerance = header.scales + 1e-9 * np.maximum(np.abs(header.mins), np.abs(header.maxs))
    excess = np.maximum(header.mins - mins, maxs - header.maxs)
    if (excess > tolerance).any():
        axis = int(np.argmax(excess - tolerance))
        raise InvalidPointCloud(f"{path}: points fall outside the header bounds by up to "
                                f"{excess[axis]:.6g} m along {AXES[axis]} (more than one scale step)")
    check_extent(path, mins, maxs, cfg, min_z_extent_m, source="data")


def read_xyz_checked(path: str | Path, cfg: IngestConfig, *, min_z_extent_m: float
                     ) -> tuple[np.ndarray, LasHeaderInfo]:
    """Validate, decode and check a LAS/LAZ file; return (xyz (n, 3) float64, header)."""
    path = Path(path)
    header = validate_header(path, cfg, min_z_extent_m=min_z_extent_m)
    return _decode_checked(path, header, cfg, min_z_extent_m), header


def _decode_checked(path: Path, header: LasHeaderInfo, cfg: IngestConfig,
                    min_z_extent_m: float) -> np.ndarray:
    if header.compressed:
        xyz = decode_xyz_sandboxed(path, header.point_count, cfg)
    else:
        xyz = _decode_in_process(path, header, cfg.chunk_points)
    check_points(path, xyz, header, cfg, min_z_extent_m)
    return xyz


def read_point_cloud(path: str | Path, cfg: IngestConfig) -> PointCloud:
    """Read a LAS 1.0-1.4 / LAZ file (point formats 0-10) into validated float64 coordinates.

    Parameters
    ----------
    path : str or Path
        The LAS or LAZ file; untrusted.
    cfg : IngestConfig
        Limits (extent, point count, flatness), chunk size and the LAZ sandbox limits.

    Returns
    -------
    PointCloud
        ``xyz`` of shape (n, 3), float64, in file order; the header; the file's SHA-256.

    Raises
    ------
    InvalidPointCloud
        One line naming the file and the broken rule, for every kind of malformed or hostile input.
    """
    path = Path(path)
    header = validate_header(path, cfg)  # before hashing: a hostile header is refused without reading it all
    # hashing overlaps decoding (hashlib and the decoders release the GIL; LAZ decodes in another process)
    with ThreadPoolExecutor(max_workers=1) as pool, reading_errors(path):
        digest = pool.submit(file_sha256, path)
        xyz = _decode_checked(path, header, cfg, cfg.min_z_extent_m)
        sha256 = digest.result()
    return PointCloud(xyz=xyz, header=header, sha256=sha256)

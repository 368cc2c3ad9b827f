"""Reading LAS/LAZ point clouds: validated header, bounded-memory chunked decode, checked coordinates.

Uncompressed LAS is decoded in this process once :func:`~app.io.header.validate_header` has proven that
every record lies inside the file. LAZ is decoded in a limited child process (:mod:`app.io.laz_sandbox`)
that streams float64 coordinates through a pipe straight into this process's array.
:func:`open_point_cloud` keeps that child (and its decoded point records) until ``labelled.laz`` is written,
so the file is decoded only once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import struct
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path

import laspy
import numpy as np

from app.config import IngestConfig
from app.errors import InvalidPointCloud
from app.io.header import AXES, LasHeaderInfo, check_extent, validate_header
from app.io.laz_sandbox import LazDecoder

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
    mins, maxs : ndarray of float64, shape (3,)
        Per-axis minimum and maximum of ``xyz`` (computed once by the checks).
    """

    xyz: np.ndarray
    header: LasHeaderInfo
    sha256: str
    mins: np.ndarray
    maxs: np.ndarray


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


def _scaled_xyz(chunk: laspy.ScaleAwarePointRecord, scales: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(k, 3) float64 scaled coordinates of one chunk of records."""
    block = np.empty((len(chunk), 3), dtype=np.float64)
    # overflow to inf is reported by check_points, with the file name, not as a warning
    with np.errstate(over="ignore", invalid="ignore"):
        for axis, name in enumerate(AXES.upper()):
            # same arithmetic as laspy's scaled view (X * scale + offset), without temporaries
            np.multiply(chunk[name], scales[axis], out=block[:, axis])
            block[:, axis] += offsets[axis]
    return block


def decode_records(source: Path, chunk_points: int, send_xyz: Callable[[np.ndarray], None], *, keep: bool
                   ) -> tuple[laspy.LasHeader, list[laspy.ScaleAwarePointRecord]]:
    """Decode ``source`` chunk by chunk, passing each chunk's (k, 3) float64 coordinates to ``send_xyz``.

    This runs inside the LAZ sandbox child, and in this process for uncompressed LAS. Returns laspy's header
    and, with ``keep``, the raw point records in file order (what
    :func:`~app.io.labelled.to_output_points` converts), else an empty list.
    """
    records = []
    with laspy.open(source, laz_backend=LAZ_BACKENDS) as reader:
        for chunk in reader.chunk_iterator(chunk_points):
            send_xyz(_scaled_xyz(chunk, reader.header.scales, reader.header.offsets))
            if keep:
                records.append(chunk)
    return reader.header, records


def _decode_in_process(path: Path, header: LasHeaderInfo, chunk_points: int) -> np.ndarray:
    xyz = np.empty((header.point_count, 3), dtype=np.float64)
    points_read = 0

    def store(block: np.ndarray) -> None:
        nonlocal points_read
        # laspy never yields more than the header's count, so the slices always fit
        xyz[points_read:points_read + len(block)] = block
        points_read += len(block)

    with reading_errors(path):
        decode_records(path, chunk_points, store, keep=False)
    return xyz[:points_read]


def check_points(path: Path, xyz: np.ndarray, header: LasHeaderInfo, cfg: IngestConfig,
                 min_z_extent_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Check decoded coordinates against the header and the ingest limits.

    Parameters
    ----------
    xyz : ndarray of float64, shape (n, 3)
        Decoded coordinates.
    header : LasHeaderInfo
        The header they were decoded under.

    Returns
    -------
    mins, maxs : ndarray of float64, shape (3,)
        Per-axis bounds of ``xyz``.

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
    return mins, maxs


def read_xyz_checked(path: str | Path, cfg: IngestConfig, *, min_z_extent_m: float
                     ) -> tuple[np.ndarray, LasHeaderInfo]:
    """Validate, decode and check a LAS/LAZ file; return (xyz (n, 3) float64, header)."""
    path = Path(path)
    header = validate_header(path, cfg, min_z_extent_m=min_z_extent_m)
    return _decode_checked(path, header, cfg, min_z_extent_m)[0], header


def _decode_checked(path: Path, header: LasHeaderInfo, cfg: IngestConfig, min_z_extent_m: float,
                    decoder: LazDecoder | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if decoder is not None:
        xyz = decoder.read_xyz(header.point_count)
    elif header.compressed:
        with LazDecoder(path, cfg, keep_points=False) as once:
            xyz = once.read_xyz(header.point_count)
    else:
        xyz = _decode_in_process(path, header, cfg.chunk_points)
    return (xyz, *check_points(path, xyz, header, cfg, min_z_extent_m))


def _read_validated(path: Path, header: LasHeaderInfo, cfg: IngestConfig,
                    decoder: LazDecoder | None) -> PointCloud:
    # hashing overlaps decoding (hashlib and the decoders release the GIL; LAZ decodes in another process)
    with ThreadPoolExecutor(max_workers=1) as pool, reading_errors(path):
        digest = pool.submit(file_sha256, path)
        xyz, mins, maxs = _decode_checked(path, header, cfg, cfg.min_z_extent_m, decoder)
        sha256 = digest.result()
    return PointCloud(xyz=xyz, header=header, sha256=sha256, mins=mins, maxs=maxs)


class PointCloudReader:
    """A validated point cloud kept open to be written out again with labels (from :func:`open_point_cloud`).

    Attributes
    ----------
    cloud : PointCloud
        Coordinates, header and hash, validated exactly as by :func:`read_point_cloud`.
    """

    def __init__(self, path: Path, cloud: PointCloud, cfg: IngestConfig, decoder: LazDecoder | None) -> None:
        self.path, self.cloud, self._cfg, self._decoder = path, cloud, cfg, decoder

    def release_coordinates(self) -> PointCloud:
        """Drop the reader's float64 coordinates (24 bytes a point) once the stages hold their own copy.

        Writing ``labelled.laz`` needs only the header (the records are kept by the decoder child, or read
        again from an uncompressed file). Returns the cloud without coordinates: ``xyz`` is (0, 3); the
        point count stays in ``header.point_count``. Any other reference to the old ``cloud.xyz`` keeps it.
        """
        self.cloud = dataclasses.replace(self.cloud, xyz=np.empty((0, 3), dtype=np.float64))
        return self.cloud

    @property
    def decoder_pid(self) -> int | None:
        """Process id of the LAZ sandbox child that holds the decoded points; None for uncompressed LAS."""
        return self._decoder.pid if self._decoder is not None else None

    def write_labelled(self, out_path: str | Path, classification: np.ndarray, storey: np.ndarray) -> None:
        """Write every point with its label and storey to ``out_path`` (LAZ if it ends in ``.laz``).

        LAZ input is not decoded again: the sandbox child that decoded it encodes its kept point records,
        under the same memory and time limits. See :func:`app.io.labelled.write_labelled` for the output.

        Parameters
        ----------
        out_path : str or Path
            Destination; written completely or not at all.
        classification : ndarray of uint8, shape (n,)
            Class code per input point (:class:`~app.constants.LeafClass`).
        storey : ndarray of int16, shape (n,)
            Storey number per input point, ``NO_STOREY`` (-1) for none.

        Raises
        ------
        ValueError
            The label arrays do not match the input's point count or dtypes.
        InvalidPointCloud
            The points cannot be written (the sandbox child failed, or the LAS input changed).
        """
        with self.writing_labelled(out_path, classification, storey):
            pass

    @contextmanager
    def writing_labelled(self, out_path: str | Path, classification: np.ndarray, storey: np.ndarray
                         ) -> Iterator[None]:
        """:meth:`write_labelled` in the background of the ``with`` block; complete when the block ends.

        For LAZ input the sandbox child encodes while the block runs (on another core); the end of the
        block waits for it and renames the output into place. If the block raises, the child is ended and
        nothing is written. Uncompressed LAS input is written in this process before the block runs.

        >>> with source.writing_labelled(out_dir / "labelled.laz", classification, storey):  # doctest: +SKIP
        ...     graph = build_graph(...)

        Raises
        ------
        ValueError, InvalidPointCloud
            As :meth:`write_labelled` (on entry for bad labels, at the end for a failed write).
        """
        # imported here: the writer module imports this one for its file-to-file wrapper
        from app.io.labelled import atomic_output, check_labels, write_labelled_points

        out_path = Path(out_path)
        point_count = self.cloud.header.point_count
        check_labels(classification, storey, point_count)
        compress = out_path.suffix.lower() == ".laz"
        with atomic_output(out_path) as temporary:
            if self._decoder is None:
                # the file is read again: validate its header again before laspy sizes anything from it
                validate_header(self.path, self._cfg)
                with reading_errors(self.path):
                    written = write_labelled_points(self.path, temporary, classification, storey,
                                                    self._cfg.chunk_points, compress)
                yield
            else:
                self._decoder.start_write(temporary, classification, storey, compress)
                try:
                    yield
                except BaseException:
                    # ended before the temporary file is removed, so the child cannot create it again
                    self._decoder.kill()
                    raise
                written = self._decoder.finish_write()
            if written != point_count:
                raise InvalidPointCloud(f"{self.path}: wrote {written} points but the header claims "
                                        f"{point_count}")


@contextmanager
def open_point_cloud(path: str | Path, cfg: IngestConfig) -> Iterator[PointCloudReader]:
    """Read and validate a LAS/LAZ file, keeping it open for :meth:`PointCloudReader.write_labelled`.

    LAZ is decoded once, in the sandbox child, which keeps the point records until the context closes
    (they count against ``cfg.laz_memory_limit_bytes``); the child is ended on exit, also on an exception.

    >>> with open_point_cloud(input_path, cfg) as source:  # doctest: +SKIP
    ...     classification, storey = label(source.cloud.xyz)
    ...     source.write_labelled(out_dir / "labelled.laz", classification, storey)

    Raises
    ------
    InvalidPointCloud
        As :func:`read_point_cloud`.
    """
    path = Path(path)
    header = validate_header(path, cfg)  # before hashing: a hostile header is refused without reading it all
    with LazDecoder(path, cfg, keep_points=True) if header.compressed else nullcontext() as decoder:
        yield PointCloudReader(path, _read_validated(path, header, cfg, decoder), cfg, decoder)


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
    return _read_validated(path, header, cfg, None)

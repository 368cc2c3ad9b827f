"""Writing ``labelled.laz``: every input point, in input order, with octonav's classification and storey.

Raw X/Y/Z integers are copied under the input's scale and offset, so coordinates are bit-identical to the
input. Codes 64..68 need the full classification byte of LAS 1.4 point formats 6..10, so formats 0..5 are
converted to the 1.4 format that keeps all their dimensions. The output appears under its final name only
once it is complete (written to a temporary name in the same directory, then renamed).
"""

from __future__ import annotations

import copy
import os
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import laspy
import numpy as np
from laspy.header import Version

from app.config import IngestConfig
from app.constants import STOREY_DIMENSION
from app.errors import InvalidPointCloud
from app.io.las import LAZ_BACKENDS, open_point_cloud

#: legacy point format -> LAS 1.4 format with the same dimensions (GPS time, RGB, wave packets)
FORMAT_14_FOR_LEGACY = {0: 6, 1: 6, 2: 7, 3: 7, 4: 9, 5: 10}
#: LAS 1.4 scan angle unit (degrees per increment); legacy formats store whole degrees
SCAN_ANGLE_STEP_DEG = 0.006


def output_header(source: laspy.LasHeader) -> laspy.LasHeader:
    """The labelled file's header for input ``source``: LAS 1.4, formats 0-5 converted, ``storey`` added.

    Raises
    ------
    InvalidPointCloud
        The input already has a ``storey`` dimension that is not int16.
    """
    header = copy.deepcopy(source)
    point_format = laspy.PointFormat(FORMAT_14_FOR_LEGACY.get(source.point_format.id, source.point_format.id))
    # the extra dimensions of the input are kept as they are (laspy.convert does the same)
    point_format.dimensions.extend(source.point_format.extra_dimensions)
    header.set_version_and_point_format(Version(1, 4), point_format)
    if STOREY_DIMENSION in point_format.dimension_names:
        existing = point_format.dimension_by_name(STOREY_DIMENSION).dtype
        if existing != np.int16:
            raise InvalidPointCloud(f"input already has a {STOREY_DIMENSION!r} dimension of type {existing}, "
                                    "not int16")
    else:
        header.add_extra_dim(laspy.ExtraBytesParams(name=STOREY_DIMENSION, type=np.int16,
                                                    description="octonav storey, -1 = none"))
    return header


def to_output_points(chunk: laspy.ScaleAwarePointRecord, header: laspy.LasHeader
                     ) -> laspy.ScaleAwarePointRecord:
    """One chunk of input records in the format of ``header`` (from :func:`output_header`), labels unset."""
    points = laspy.ScaleAwarePointRecord.zeros(len(chunk), header=header)
    source, output = chunk.array.dtype, points.array.dtype
    if all(output.fields.get(name) == field for name, field in source.fields.items()):
        # a 1.4 input record is the leading part of the output record: one byte copy, not laspy's copy per
        # dimension and bit field (20 times faster)
        output_bytes = points.array.view(np.uint8).reshape(len(chunk), output.itemsize)
        output_bytes[:, :source.itemsize] = chunk.array.view(np.uint8).reshape(len(chunk), source.itemsize)
    else:
        points.copy_fields_from(chunk)
    if chunk.point_format.id < 6:
        points.scan_angle = np.rint(chunk.scan_angle_rank / SCAN_ANGLE_STEP_DEG).astype(np.int16)
    return points


def write_output_points(source_header: laspy.LasHeader, header: laspy.LasHeader,
                        points: Iterable[laspy.ScaleAwarePointRecord], destination: Path,
                        classification: np.ndarray, storey: np.ndarray, compress: bool) -> int:
    """Set the labels of output ``points`` (chunks in order, from :func:`to_output_points`) and write them.

    Returns the points written. Runs in the LAZ sandbox child for LAZ input, which converts its decoded
    records once and may write them several times.
    """
    written = 0
    with laspy.open(destination, mode="w", header=header, do_compress=compress,
                    laz_backend=LAZ_BACKENDS if compress else None) as writer:
        for chunk in points:
            end = written + len(chunk)
            chunk.classification = classification[written:end]
            chunk[STOREY_DIMENSION] = storey[written:end]
            writer.write_points(chunk)
            written = end
        # after the points: laspy reads the EVLRs of a non-seekable input only once its points are read
        if source_header.evlrs:
            writer.write_evlrs(source_header.evlrs)
    return written


def write_labelled_points(source: Path, destination: Path, classification: np.ndarray, storey: np.ndarray,
                          chunk_points: int, compress: bool) -> int:
    """Copy ``source`` chunk by chunk to ``destination`` with new labels; return points written."""
    with laspy.open(source, laz_backend=LAZ_BACKENDS) as reader:
        header = output_header(reader.header)
        points = (to_output_points(chunk, header) for chunk in reader.chunk_iterator(chunk_points))
        return write_output_points(reader.header, header, points, destination, classification, storey,
                                   compress)


def check_labels(classification: np.ndarray, storey: np.ndarray, point_count: int) -> None:
    """Raise ValueError unless the label arrays are uint8 and int16 of shape (point_count,)."""
    for name, array, dtype in (("classification", classification, np.uint8), ("storey", storey, np.int16)):
        if array.shape != (point_count,) or array.dtype != dtype:
            raise ValueError(f"{name} must be {np.dtype(dtype)} of shape ({point_count},), "
                             f"got {array.dtype} of shape {array.shape}")


@contextmanager
def atomic_output(out_path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``out_path``; renamed to it only if the block completes."""
    handle, temporary_name = tempfile.mkstemp(dir=out_path.parent, prefix=f".{out_path.name}.", suffix=".tmp")
    os.close(handle)
    temporary = Path(temporary_name)
    try:
        yield temporary
        # mkstemp creates 0600; a finished output gets the usual permissions (0666 less the umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, out_path)
    finally:
        temporary.unlink(missing_ok=True)


def write_labelled(input_path: str | Path, out_path: str | Path, classification: np.ndarray,
                   storey: np.ndarray, cfg: IngestConfig) -> None:
    """Read ``input_path`` and write every point with its label and storey to ``out_path``.

    A pipeline that has already read the input writes through its
    :meth:`~app.io.las.PointCloudReader.write_labelled` instead, which does not decode the input again.

    Parameters
    ----------
    input_path : str or Path
        The LAS/LAZ file the labels belong to (validated as by :func:`~app.io.las.read_point_cloud`).
    out_path : str or Path
        Destination, LAZ if it ends in ``.laz``; written completely or not at all.
    classification : ndarray of uint8, shape (n,)
        Class code per input point (:class:`~app.constants.LeafClass`).
    storey : ndarray of int16, shape (n,)
        Storey number per input point, ``NO_STOREY`` (-1) for none.
    cfg : IngestConfig
        Limits and chunk size.

    Raises
    ------
    ValueError
        The label arrays do not match the input's point count or dtypes.
    InvalidPointCloud
        The input cannot be read or decoded.
    """
    with open_point_cloud(input_path, cfg) as source:
        source.write_labelled(out_path, classification, storey)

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
from pathlib import Path

import laspy
import numpy as np
from laspy.header import Version

from app.config import IngestConfig
from app.constants import STOREY_DIMENSION
from app.errors import InvalidPointCloud
from app.io.header import validate_header
from app.io.las import LAZ_BACKENDS
from app.io.laz_sandbox import run_sandboxed

#: legacy point format -> LAS 1.4 format with the same dimensions (GPS time, RGB, wave packets)
FORMAT_14_FOR_LEGACY = {0: 6, 1: 6, 2: 7, 3: 7, 4: 9, 5: 10}
#: LAS 1.4 scan angle unit (degrees per increment); legacy formats store whole degrees
SCAN_ANGLE_STEP_DEG = 0.006


def _output_header(source: laspy.LasHeader) -> laspy.LasHeader:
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


def write_labelled_points(source: Path, destination: Path, classification: np.ndarray, storey: np.ndarray,
                          chunk_points: int, compress: bool) -> int:
    """Copy ``source`` chunk by chunk to ``destination`` with new labels; return points written.

    Runs in this process for LAS input and in the LAZ sandbox child for LAZ input.
    """
    written = 0
    with laspy.open(source, laz_backend=LAZ_BACKENDS) as reader:
        legacy = reader.header.point_format.id < 6
        header = _output_header(reader.header)
        with laspy.open(destination, mode="w", header=header, do_compress=compress,
                        laz_backend=LAZ_BACKENDS if compress else None) as writer:
            for chunk in reader.chunk_iterator(chunk_points):
                end = written + len(chunk)
                points = laspy.ScaleAwarePointRecord.zeros(len(chunk), header=header)
                points.copy_fields_from(chunk)
                if legacy:
                    points.scan_angle = np.rint(chunk.scan_angle_rank / SCAN_ANGLE_STEP_DEG).astype(np.int16)
                points.classification = classification[written:end]
                points[STOREY_DIMENSION] = storey[written:end]
                writer.write_points(points)
                written = end
            if reader.header.evlrs:
                writer.write_evlrs(reader.header.evlrs)
    return written


def _check_labels(classification: np.ndarray, storey: np.ndarray, point_count: int) -> None:
    for name, array, dtype in (("classification", classification, np.uint8), ("storey", storey, np.int16)):
        if array.shape != (point_count,) or array.dtype != dtype:
            raise ValueError(f"{name} must be {np.dtype(dtype)} of shape ({point_count},), "
                             f"got {array.dtype} of shape {array.shape}")


def write_labelled(input_path: str | Path, out_path: str | Path, classification: np.ndarray,
                   storey: np.ndarray, cfg: IngestConfig) -> None:
    """Write every input point with its label and storey to ``out_path`` (LAZ if it ends in ``.laz``).

    Parameters
    ----------
    input_path : str or Path
        The LAS/LAZ file the labels belong to (validated again; LAZ is decoded in the sandbox).
    out_path : str or Path
        Destination; written completely or not at all.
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
    input_path, out_path = Path(input_path), Path(out_path)
    header = validate_header(input_path, cfg)
    _check_labels(classification, storey, header.point_count)
    compress = out_path.suffix.lower() == ".laz"
    handle, temporary_name = tempfile.mkstemp(dir=out_path.parent, prefix=f".{out_path.name}.", suffix=".tmp")
    os.close(handle)
    temporary = Path(temporary_name)
    try:
        if header.compressed:
            with tempfile.TemporaryDirectory(prefix="octonav-labels-") as scratch:
                labels = Path(scratch) / "labels.npz"
                np.savez(labels, classification=classification, storey=storey)
                result = run_sandboxed(input_path, "label", [str(input_path.resolve()), str(temporary),
                                                             str(labels), str(cfg.chunk_points),
                                                             str(int(compress))], cfg)
            written = int(result["points_written"])
        else:
            written = write_labelled_points(input_path, temporary, classification, storey, cfg.chunk_points,
                                            compress)
        if written != header.point_count:
            raise InvalidPointCloud(f"{input_path}: read {written} points but the header claims "
                                    f"{header.point_count}")
        # mkstemp creates 0600; a finished output gets the usual permissions (0666 less the umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, out_path)
    finally:
        temporary.unlink(missing_ok=True)

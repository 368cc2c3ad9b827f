"""Raw LAS/LAZ header parsing and validation, done with :mod:`struct` before laspy touches the file.

A hostile header (PDAL ``Header::validate`` style checks) must be rejected before any reader sizes a buffer
from it: laspy trusts counts and offsets, and a single wrong field can make it allocate gigabytes or read a
truncated file without complaint.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from app.config import IngestConfig
from app.errors import InvalidPointCloud

#: bytes of the public header block per minor version (LAS 1.0 shares the 1.1/1.2 layout)
HEADER_SIZE_BY_MINOR = {0: 227, 1: 227, 2: 227, 3: 235, 4: 375}
#: point formats each minor version allows (LAS specification, "Point Data Record Format" per version)
FORMATS_BY_MINOR = {0: range(0, 2), 1: range(0, 2), 2: range(0, 4), 3: range(0, 6), 4: range(0, 11)}
#: bytes of one record of each point format without extra bytes
MIN_RECORD_LENGTH = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
VLR_HEADER_SIZE = 54
EVLR_HEADER_SIZE = 60
#: bit 7 of the point format id marks LASzip-compressed points; bit 6 was an older, unsupported marker
LAZ_FORMAT_BIT = 0x80
LASZIP_USER_ID = "laszip encoded"
LASZIP_RECORD_ID = 22204
PROJECTION_USER_ID = "LASF_Projection"
WKT_RECORD_ID = 2112
GEOKEY_RECORD_ID = 34735
#: GeoTIFF keys naming an EPSG code: ProjectedCSTypeGeoKey, then GeographicTypeGeoKey
EPSG_GEOKEYS = (3072, 2048)
GEOKEY_USER_DEFINED = 32767
#: CRS records longer than this are not parsed (a WKT is a few kB; this bounds what a hostile EVLR costs)
MAX_CRS_RECORD_BYTES = 1 << 20

# public header block up to the bounds, identical in all versions (227 bytes)
_HEADER = struct.Struct("<4sHH16sBB32s32sHHHIIBHI5I3d3d6d")
_EVLR_FIELDS = struct.Struct("<QIQ")  # 1.4: start of first EVLR, number of EVLRs, 64-bit point count
_VLR = struct.Struct("<H16sHH32s")
_EVLR = struct.Struct("<H16sHQ32s")
AXES = "xyz"


@dataclass(frozen=True, eq=False)
class LasHeaderInfo:
    """The validated facts of a LAS/LAZ header.

    ``scales``, ``offsets``, ``mins`` and ``maxs`` are read-only float64 arrays of shape (3,) in x, y, z
    order (so ``eq`` is identity: arrays have no single truth value).
    """

    version: tuple[int, int]
    point_format: int
    point_count: int
    record_length: int
    scales: np.ndarray
    offsets: np.ndarray
    mins: np.ndarray
    maxs: np.ndarray
    compressed: bool
    crs: str | None


def _fail(path: Path, rule: str) -> InvalidPointCloud:
    return InvalidPointCloud(f"{path}: {rule}")


def _read_at(stream: BinaryIO, offset: int, size: int) -> bytes:
    stream.seek(offset)
    return stream.read(size)


def _decode_user_id(raw: bytes, path: Path, what: str) -> str:
    try:
        return raw.split(b"\0")[0].decode("utf-8")
    except UnicodeDecodeError:
        raise _fail(path, f"{what} has a user id that is not UTF-8 ({raw[:16]!r})") from None


def _crs_from_record(user_id: str, record_id: int, data: bytes) -> str | None:
    """WKT text of an OGC WKT record, ``EPSG:n`` of a GeoKeyDirectory, None for any other record."""
    if user_id != PROJECTION_USER_ID:
        return None
    if record_id == WKT_RECORD_ID:
        wkt = data.split(b"\0")[0].decode("utf-8", errors="replace").strip()
        return wkt or None
    if record_id == GEOKEY_RECORD_ID and len(data) >= 8:
        keys = np.frombuffer(data[: len(data) // 2 * 2], dtype="<u2")
        entries = keys[4: 4 + 4 * int(keys[3])]
        entries = entries[: entries.size // 4 * 4].reshape(-1, 4)
        for key_id in EPSG_GEOKEYS:
            # column 1 == 0: the value is stored inline (not in a separate TIFF tag)
            hit = entries[(entries[:, 0] == key_id) & (entries[:, 1] == 0)]
            if hit.size and 0 < int(hit[0, 3]) != GEOKEY_USER_DEFINED:
                return f"EPSG:{int(hit[0, 3])}"
    return None


def _walk_vlrs(stream: BinaryIO, path: Path, start: int, count: int, end: int) -> tuple[bool, str | None]:
    """Check that ``count`` VLRs from ``start`` end by ``end``; return (has LASzip VLR, CRS or None)."""
    has_laszip, wkt, epsg = False, None, None
    position = start
    for index in range(count):
        raw = _read_at(stream, position, VLR_HEADER_SIZE)
        if len(raw) < VLR_HEADER_SIZE or position + VLR_HEADER_SIZE > end:
            raise _fail(path, f"VLR {index} header runs past the start of the point data at byte {end}")
        _, user_raw, record_id, length, _ = _VLR.unpack(raw)
        user_id = _decode_user_id(user_raw, path, f"VLR {index}")
        data_start = position + VLR_HEADER_SIZE
        if data_start + length > end:
            raise _fail(path, f"VLR {index} ({user_id!r}, record {record_id}) of {length} bytes runs past "
                              f"the start of the point data at byte {end}")
        has_laszip |= user_id == LASZIP_USER_ID and record_id == LASZIP_RECORD_ID
        if user_id == PROJECTION_USER_ID:
            crs = _crs_from_record(user_id, record_id, _read_at(stream, data_start, length))
            if record_id == WKT_RECORD_ID:
                wkt = wkt or crs
            else:
                epsg = epsg or crs
        position = data_start + length
    return has_laszip, wkt or epsg


def _walk_evlrs(stream: BinaryIO, path: Path, start: int, count: int, file_size: int) -> str | None:
    """Check that ``count`` EVLRs from ``start`` fit in the file; return the CRS of a WKT EVLR, if any."""
    crs = None
    position = start
    for index in range(count):
        raw = _read_at(stream, position, EVLR_HEADER_SIZE)
        if len(raw) < EVLR_HEADER_SIZE:
            raise _fail(path, f"EVLR {index} of {count} starts at byte {position}, past the end of the file "
                              f"({file_size} bytes)")
        _, user_raw, record_id, length, _ = _EVLR.unpack(raw)
        user_id = _decode_user_id(user_raw, path, f"EVLR {index}")
        data_start = position + EVLR_HEADER_SIZE
        if data_start + length > file_size:
            raise _fail(path, f"EVLR {index} ({user_id!r}) of {length} bytes runs past the end of the file "
                              f"({file_size} bytes)")
        if crs is None and length <= MAX_CRS_RECORD_BYTES and user_id == PROJECTION_USER_ID:
            crs = _crs_from_record(user_id, record_id, _read_at(stream, data_start, length))
        position = data_start + length
    return crs


def _check_numbers(path: Path, scales, offsets, mins, maxs, cfg: IngestConfig, min_z_extent_m: float) -> None:
    for axis, scale, offset in zip(AXES, scales, offsets, strict=True):
        if not (math.isfinite(scale) and scale > 0):
            raise _fail(path, f"{axis} scale factor {scale} must be finite and > 0")
        if not math.isfinite(offset):
            raise _fail(path, f"{axis} offset {offset} is not finite")
    if not all(math.isfinite(v) for v in (*mins, *maxs)):
        raise _fail(path, f"header bounds are not finite (min {list(mins)}, max {list(maxs)})")
    check_extent(path, np.asarray(mins), np.asarray(maxs), cfg, min_z_extent_m, source="header")


def check_extent(path: Path, mins: np.ndarray, maxs: np.ndarray, cfg: IngestConfig, min_z_extent_m: float,
                 *, source: str) -> None:
    """Bounds ordered, extent at most ``cfg.max_extent_m`` per axis, z extent at least ``min_z_extent_m``.

    Raises
    ------
    InvalidPointCloud
        Naming ``source`` ("header" or "data") and the axis that breaks the rule.
    """
    for axis, low, high in zip(AXES, mins, maxs, strict=True):
        if low > high:
            raise _fail(path, f"{source} bounds min {axis} {low} > max {axis} {high}")
        if high - low > cfg.max_extent_m:
            raise _fail(path, f"{source} extent {high - low:.3f} m along {axis} exceeds "
                              f"ingest.max_extent_m = {cfg.max_extent_m} m")
    z_extent = maxs[2] - mins[2]
    if z_extent < min_z_extent_m:
        raise _fail(path, f"{source} z extent {z_extent:.3f} m is below ingest.min_z_extent_m = "
                          f"{min_z_extent_m} m (flat or degenerate cloud)")


def validate_header(path: str | Path, cfg: IngestConfig, *, min_z_extent_m: float | None = None
                    ) -> LasHeaderInfo:
    """Parse and check the header, VLRs and EVLRs of a LAS/LAZ file without trusting any field.

    ``min_z_extent_m`` overrides ``cfg.min_z_extent_m`` (a trajectory is legitimately flat).

    Raises
    ------
    InvalidPointCloud
        One line naming the file and the broken rule.
    """
    path = Path(path)
    min_z = cfg.min_z_extent_m if min_z_extent_m is None else min_z_extent_m
    try:
        with path.open("rb") as stream:
            file_size = path.stat().st_size
            return _validate(stream, path, file_size, cfg, min_z)
    except OSError as error:
        raise _fail(path, f"cannot be read ({error.strerror or error})") from error


def _validate(stream: BinaryIO, path: Path, file_size: int, cfg: IngestConfig, min_z: float) -> LasHeaderInfo:
    head = stream.read(HEADER_SIZE_BY_MINOR[4])
    if head[:4] != b"LASF":
        raise _fail(path, f"is not a LAS/LAZ file (starts with {head[:4]!r}, not the signature b'LASF')")
    if len(head) < _HEADER.size:
        raise _fail(path, f"header is truncated ({file_size} bytes; a LAS header has at least "
                          f"{_HEADER.size})")
    (_, _, _, _, major, minor, _, _, _, _, header_size, point_offset, n_vlrs, format_id, record_length,
     legacy_count, *rest) = _HEADER.unpack_from(head)
    scales, offsets, bounds = rest[5:8], rest[8:11], rest[11:17]
    maxs, mins = bounds[0::2], bounds[1::2]
    if major != 1 or minor not in HEADER_SIZE_BY_MINOR:
        raise _fail(path, f"unsupported LAS version {major}.{minor} (supported: 1.0 to 1.4)")
    min_header = HEADER_SIZE_BY_MINOR[minor]
    if header_size < min_header:
        raise _fail(path, f"header size {header_size} is smaller than the {min_header} bytes of "
                          f"LAS 1.{minor}")
    if header_size > file_size or len(head) < min_header:
        raise _fail(path, f"header size {header_size} exceeds the file size ({file_size} bytes)")
    compressed = bool(format_id & LAZ_FORMAT_BIT)
    point_format = format_id & ~LAZ_FORMAT_BIT
    if point_format not in FORMATS_BY_MINOR[minor]:
        allowed = FORMATS_BY_MINOR[minor]
        raise _fail(path, f"point format {point_format} (id byte {format_id}) is not allowed in "
                          f"LAS 1.{minor} (allowed: {allowed.start}..{allowed.stop - 1})")
    if record_length < MIN_RECORD_LENGTH[point_format]:
        raise _fail(path, f"record length {record_length} is shorter than the "
                          f"{MIN_RECORD_LENGTH[point_format]} bytes of point format {point_format}")
    evlr_start, n_evlrs, point_count = 0, 0, legacy_count
    if minor >= 4:
        evlr_start, n_evlrs, count_64 = _EVLR_FIELDS.unpack_from(head, 235)
        if legacy_count not in (0, count_64):
            raise _fail(path, f"legacy point count {legacy_count} disagrees with the 64-bit count {count_64}")
        point_count = count_64
    if point_count == 0:
        raise _fail(path, "holds no points (point count 0)")
    if point_count > cfg.max_points:
        raise _fail(path, f"claims {point_count} points, more than ingest.max_points = {cfg.max_points}")
    if point_offset < header_size:
        raise _fail(path, f"offset to point data {point_offset} lies inside the {header_size}-byte header")
    if point_offset > file_size:
        raise _fail(path, f"offset to point data {point_offset} lies beyond the end of the file "
                          f"({file_size} bytes)")
    if VLR_HEADER_SIZE * n_vlrs > point_offset - header_size:
        raise _fail(path, f"{n_vlrs} VLRs ({VLR_HEADER_SIZE} bytes each at least) do not fit in the "
                          f"{point_offset - header_size} bytes between the header and the point data")
    has_laszip, crs = _walk_vlrs(stream, path, header_size, n_vlrs, point_offset)
    points_end = _check_point_data(stream, path, file_size, point_offset, point_count, record_length,
                                   compressed, has_laszip)
    if n_evlrs:
        if evlr_start < points_end:
            raise _fail(path, f"first EVLR at byte {evlr_start} overlaps the point data "
                              f"(ends at {points_end})")
        crs = crs or _walk_evlrs(stream, path, evlr_start, n_evlrs, file_size)
    elif not compressed and file_size - points_end >= record_length:
        # whole records beyond the claimed ones and nothing else to hold them: the count is a lie
        extra = (file_size - points_end) // record_length
        raise _fail(path, f"header claims {point_count} points but the file holds {point_count + extra} "
                          f"whole records of {record_length} bytes; the header's point count is wrong")
    _check_numbers(path, scales, offsets, mins, maxs, cfg, min_z)

    def frozen(values) -> np.ndarray:
        array = np.array(values, dtype=np.float64)
        array.flags.writeable = False
        return array

    return LasHeaderInfo(version=(major, minor), point_format=point_format, point_count=point_count,
                         record_length=record_length, scales=frozen(scales), offsets=frozen(offsets),
                         mins=frozen(mins), maxs=frozen(maxs), compressed=compressed, crs=crs)


def _check_point_data(stream: BinaryIO, path: Path, file_size: int, point_offset: int, point_count: int,
                      record_length: int, compressed: bool, has_laszip: bool) -> int:
    """Check that the point data fits in the file; return the byte where it ends (LAZ: a lower bound)."""
    if not compressed:
        available = file_size - point_offset
        if point_count * record_length > available:
            whole, partial = divmod(available, record_length)
            inside = f" and ends inside record {whole}" if partial else ""
            raise _fail(path, f"point data is truncated: header claims {point_count} points of "
                              f"{record_length} bytes but the file holds {whole} whole records{inside}")
        return point_offset + point_count * record_length
    if not has_laszip:
        raise _fail(path, "is compressed (point format bit 7) but has no LASzip VLR")
    # a LAZ point block starts with the int64 offset of its chunk table; -1 marks a streamed file without one
    raw = _read_at(stream, point_offset, 8)
    chunk_table = struct.unpack("<q", raw)[0] if len(raw) == 8 else None
    if chunk_table is None or (chunk_table != -1 and not point_offset + 8 <= chunk_table <= file_size - 8):
        raise _fail(path, f"LAZ chunk table offset {chunk_table} lies outside the point data "
                          f"(bytes {point_offset + 8}..{file_size})")
    return point_offset + 8

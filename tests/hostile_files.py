"""Generators of hostile LAS/LAZ files, one per validation rule or failure mode.

Each generator writes one file into a directory and returns a :class:`HostileFile` with the message fragment
that :func:`app.io.read_point_cloud` must raise under the default :class:`~app.config.IngestConfig`.
Files start from a small valid cloud and have one header field or byte changed, found by offset.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import laspy
import numpy as np

# byte offsets of public header fields (LAS 1.0-1.4 share them up to the bounds)
VERSION_MINOR = 25
HEADER_SIZE = 94
POINT_OFFSET = 96
NUMBER_OF_VLRS = 100
POINT_FORMAT = 104
RECORD_LENGTH = 105
LEGACY_COUNT = 107
SCALES = 131
OFFSETS = 155
BOUNDS = 179  # max x, min x, max y, min y, max z, min z
START_OF_FIRST_EVLR = 235
NUMBER_OF_EVLRS = 243
COUNT_64 = 247
FIRST_VLR = 227  # LAS 1.0-1.2
POINTS = 1000
BOX_M = (10.0, 8.0, 6.0)


@dataclass(frozen=True)
class HostileFile:
    path: Path
    expected: str


def cloud_xyz(count: int = POINTS, box_m: tuple[float, float, float] = BOX_M, seed: int = 0) -> np.ndarray:
    """Uniform points spanning exactly an axis-aligned box with one corner at the origin, (count, 3)."""
    xyz = np.random.default_rng(seed).uniform((0.0, 0.0, 0.0), box_m, size=(count, 3))
    xyz[:2] = ((0.0, 0.0, 0.0), box_m)  # the extent is exactly the box, so messages can quote it
    return xyz


def write_cloud(path: Path, xyz: np.ndarray | None = None, *, version: str = "1.2", point_format: int = 3,
                scale: float = 0.001, vlrs: tuple[laspy.VLR, ...] = ()) -> Path:
    """Write a valid LAS/LAZ (by suffix) with the given coordinates and random other dimensions."""
    xyz = cloud_xyz() if xyz is None else xyz
    header = laspy.LasHeader(version=version, point_format=point_format)
    header.scales = np.full(3, scale)
    header.offsets = np.floor(xyz.min(axis=0))
    for vlr in vlrs:
        header.vlrs.append(vlr)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rng = np.random.default_rng(1)
    las.intensity = rng.integers(0, 65535, len(xyz), dtype=np.uint16)
    las.write(path)
    return path


def patch(path: Path, offset: int, fmt: str, *values) -> None:
    data = bytearray(path.read_bytes())
    struct.pack_into(fmt, data, offset, *values)
    path.write_bytes(bytes(data))


def _u32(path: Path, offset: int) -> int:
    return struct.unpack_from("<I", path.read_bytes(), offset)[0]


def chunk_table_offset(path: Path) -> int:
    """Byte offset of a LAZ file's chunk table: the int64 at the start of the point data."""
    return struct.unpack_from("<q", path.read_bytes(), _u32(path, POINT_OFFSET))[0]


def not_las_text(d: Path) -> HostileFile:
    path = d / "points.las"
    path.write_text("x y z\n" + "1.0 2.0 3.0\n" * 100)
    return HostileFile(path, "is not a LAS/LAZ file")


def random_bytes(d: Path) -> HostileFile:
    path = d / "random.laz"
    path.write_bytes(np.random.default_rng(7).bytes(4096))
    return HostileFile(path, "is not a LAS/LAZ file")


def header_truncated(d: Path) -> HostileFile:
    path = write_cloud(d / "short_header.las")
    path.write_bytes(path.read_bytes()[:150])
    return HostileFile(path, "header is truncated")


def truncated_mid_record(d: Path) -> HostileFile:
    path = write_cloud(d / "mid_record.las")
    path.write_bytes(path.read_bytes()[: _u32(path, POINT_OFFSET) + 500 * 34 + 10])
    return HostileFile(path, "holds 500 whole records and ends inside record 500")


def cut_on_record_boundary(d: Path) -> HostileFile:
    path = write_cloud(d / "boundary.las")
    path.write_bytes(path.read_bytes()[: _u32(path, POINT_OFFSET) + 900 * 34])
    return HostileFile(path, "header claims 1000 points of 34 bytes but the file holds 900 whole records")


def count_exceeds_data(d: Path) -> HostileFile:
    path = write_cloud(d / "count_high.las")
    patch(path, LEGACY_COUNT, "<I", POINTS + 100)
    return HostileFile(path, "header claims 1100 points of 34 bytes but the file holds 1000 whole records")


def zero_points(d: Path) -> HostileFile:
    path = write_cloud(d / "zero.las")
    patch(path, LEGACY_COUNT, "<I", 0)
    return HostileFile(path, "holds no points (point count 0)")


def nan_offset(d: Path) -> HostileFile:
    path = write_cloud(d / "nan.las")
    patch(path, OFFSETS, "<d", math.nan)
    return HostileFile(path, "x offset nan is not finite")


def inf_coordinates(d: Path) -> HostileFile:
    # scale * raw X overflows float64 for raw X above ~1800, though scale and header bounds are finite
    path = write_cloud(d / "inf.las")
    patch(path, SCALES, "<d", 1e305)
    return HostileFile(path, "points have non-finite coordinates")


def inf_bounds(d: Path) -> HostileFile:
    path = write_cloud(d / "inf_bounds.las")
    patch(path, BOUNDS, "<d", math.inf)
    return HostileFile(path, "header bounds are not finite")


def zero_scale(d: Path) -> HostileFile:
    path = write_cloud(d / "zero_scale.las")
    patch(path, SCALES, "<d", 0.0)
    return HostileFile(path, "x scale factor 0.0 must be finite and > 0")


def negative_scale(d: Path) -> HostileFile:
    path = write_cloud(d / "negative_scale.las")
    patch(path, SCALES + 16, "<d", -0.001)
    return HostileFile(path, "z scale factor -0.001 must be finite and > 0")


def extent_exceeds_limit(d: Path) -> HostileFile:
    path = write_cloud(d / "wide.las", cloud_xyz(box_m=(3000.0, 8.0, 6.0)))
    return HostileFile(path, "header extent 3000.000 m along x exceeds ingest.max_extent_m = 2000.0 m")


def flat_in_z(d: Path) -> HostileFile:
    path = write_cloud(d / "flat.las", cloud_xyz(box_m=(10.0, 8.0, 0.1)))
    return HostileFile(path, "header z extent 0.100 m is below ingest.min_z_extent_m = 0.5 m")


def flat_data_tall_header(d: Path) -> HostileFile:
    path = write_cloud(d / "flat_data.las", cloud_xyz(box_m=(10.0, 8.0, 0.1)))
    patch(path, BOUNDS + 32, "<d", 10.0)  # header max z says 10 m, the points stay within 0.1 m
    return HostileFile(path, "data z extent 0.100 m is below ingest.min_z_extent_m = 0.5 m")


def inverted_bounds(d: Path) -> HostileFile:
    path = write_cloud(d / "inverted.las")
    patch(path, BOUNDS + 16, "<dd", -1.0, 5.0)  # max y < min y
    return HostileFile(path, "header bounds min y 5.0 > max y -1.0")


def lying_bounds(d: Path) -> HostileFile:
    path = write_cloud(d / "lying.las")
    patch(path, BOUNDS, "<d", 5.0)  # the points reach x = 10 m
    return HostileFile(path, "points fall outside the header bounds")


def vlr_count_near_2_32(d: Path) -> HostileFile:
    path = write_cloud(d / "vlrs.las")
    patch(path, NUMBER_OF_VLRS, "<I", 2**32 - 2)
    return HostileFile(path, "4294967294 VLRs (54 bytes each at least) do not fit")


def vlr_overruns_points(d: Path) -> HostileFile:
    path = write_cloud(d / "vlr_long.las", vlrs=(laspy.VLR("octonav", 1, "test", b"abcd"),))
    patch(path, FIRST_VLR + 20, "<H", 60000)  # record length after the VLR header
    return HostileFile(path, "VLR 0 ('octonav', record 1) of 60000 bytes runs past the start of the point")


def non_utf8_vlr_user_id(d: Path) -> HostileFile:
    path = write_cloud(d / "vlr_user.las", vlrs=(laspy.VLR("octonav", 1, "test", b"abcd"),))
    patch(path, FIRST_VLR + 2, "<4s", b"\xff\xfe\xfd\xfc")
    return HostileFile(path, "VLR 0 has a user id that is not UTF-8")


def huge_point_offset(d: Path) -> HostileFile:
    path = write_cloud(d / "offset.las")
    patch(path, POINT_OFFSET, "<I", 2**32 - 1)
    return HostileFile(path, "offset to point data 4294967295 lies beyond the end of the file")


def point_offset_inside_header(d: Path) -> HostileFile:
    path = write_cloud(d / "offset_small.las")
    patch(path, POINT_OFFSET, "<I", 100)
    return HostileFile(path, "offset to point data 100 lies inside the 227-byte header")


def header_size_too_small(d: Path) -> HostileFile:
    path = write_cloud(d / "header_size.las")
    patch(path, HEADER_SIZE, "<H", 100)
    return HostileFile(path, "header size 100 is smaller than the 227 bytes of LAS 1.2")


def huge_point_count(d: Path) -> HostileFile:
    path = write_cloud(d / "huge_count.las", version="1.4", point_format=6)
    patch(path, COUNT_64, "<Q", 2**40)
    return HostileFile(path, f"claims {2**40} points, more than ingest.max_points")


def legacy_count_disagrees(d: Path) -> HostileFile:
    path = write_cloud(d / "legacy_count.las", version="1.4", point_format=6)
    patch(path, LEGACY_COUNT, "<I", 5)
    return HostileFile(path, "legacy point count 5 disagrees with the 64-bit count 1000")


def unsupported_version(d: Path) -> HostileFile:
    path = write_cloud(d / "version.las")
    patch(path, VERSION_MINOR, "<B", 5)
    return HostileFile(path, "unsupported LAS version 1.5")


def format_not_allowed(d: Path) -> HostileFile:
    path = write_cloud(d / "format.las")
    patch(path, POINT_FORMAT, "<B", 6)
    return HostileFile(path, "point format 6 (id byte 6) is not allowed in LAS 1.2 (allowed: 0..3)")


def record_length_too_short(d: Path) -> HostileFile:
    path = write_cloud(d / "record.las")
    patch(path, RECORD_LENGTH, "<H", 20)
    return HostileFile(path, "record length 20 is shorter than the 34 bytes of point format 3")


def compressed_without_laszip(d: Path) -> HostileFile:
    path = write_cloud(d / "fake_compressed.las")
    patch(path, POINT_FORMAT, "<B", 0x80 | 3)
    return HostileFile(path, "is compressed (point format bit 7) but has no LASzip VLR")


def evlrs_past_end(d: Path) -> HostileFile:
    path = write_cloud(d / "evlr.las", version="1.4", point_format=6)
    patch(path, START_OF_FIRST_EVLR, "<QI", path.stat().st_size, 5)
    return HostileFile(path, "EVLR 0 of 5 starts at byte")


def laz_corrupt_chunk_table(d: Path) -> HostileFile:
    path = write_cloud(d / "chunk_table.laz", version="1.4", point_format=6)
    # chunk table: u32 version, u32 number of chunks, compressed entries; this is the top byte of the count
    patch(path, chunk_table_offset(path) + 7, "<B", 0x7F)
    return HostileFile(path, "LAZ point data could not be decoded")


def laz_truncated(d: Path) -> HostileFile:
    path = write_cloud(d / "laz_cut.laz", version="1.4", point_format=6)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return HostileFile(path, "LAZ chunk table offset")


def laz_count_exceeds_data(d: Path) -> HostileFile:
    path = write_cloud(d / "laz_count.laz", version="1.4", point_format=6)
    patch(path, COUNT_64, "<Q", POINTS + 500)
    return HostileFile(path, "LAZ point data could not be decoded")


GENERATORS: tuple[Callable[[Path], HostileFile], ...] = (
    not_las_text, random_bytes, header_truncated, truncated_mid_record, cut_on_record_boundary,
    count_exceeds_data, zero_points, nan_offset, inf_coordinates, inf_bounds, zero_scale, negative_scale,
    extent_exceeds_limit, flat_in_z, flat_data_tall_header, inverted_bounds, lying_bounds,
    vlr_count_near_2_32, vlr_overruns_points, non_utf8_vlr_user_id, huge_point_offset,
    point_offset_inside_header, header_size_too_small, huge_point_count, legacy_count_disagrees,
    unsupported_version, format_not_allowed, record_length_too_short, compressed_without_laszip,
    evlrs_past_end, laz_corrupt_chunk_table, laz_truncated, laz_count_exceeds_data,
)


def generate_all(directory: Path) -> list[HostileFile]:
    """Write every hostile file into ``directory``."""
    return [generator(directory) for generator in GENERATORS]

"""Raw header parsing and validation: agreement with laspy on valid files, one rule per test otherwise."""

from __future__ import annotations

import laspy
import numpy as np
import pytest
from hostile_files import (
    COUNT_64,
    LEGACY_COUNT,
    POINT_FORMAT,
    SCALES,
    VERSION_MINOR,
    cloud_xyz,
    patch,
    write_cloud,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app.config import IngestConfig
from app.errors import InvalidPointCloud
from app.io import validate_header

CFG = IngestConfig()
VERSION_FORMATS = [("1.2", 0), ("1.2", 1), ("1.2", 2), ("1.2", 3), ("1.3", 4), ("1.3", 5)] + [
    ("1.4", f) for f in range(11)
]


@pytest.mark.parametrize(("version", "point_format"), VERSION_FORMATS)
@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_header_agrees_with_laspy(tmp_path, version, point_format, suffix):
    path = write_cloud(tmp_path / f"c{suffix}", version=version, point_format=point_format)
    info = validate_header(path, CFG)
    with laspy.open(path) as reader:
        reference = reader.header
    assert info.version == (reference.version.major, reference.version.minor)
    assert info.point_format == reference.point_format.id
    assert info.point_count == reference.point_count == 1000
    assert info.record_length == reference.point_format.size
    assert info.compressed is (suffix == ".laz")
    np.testing.assert_array_equal(info.scales, reference.scales)
    np.testing.assert_array_equal(info.offsets, reference.offsets)
    np.testing.assert_array_equal(info.mins, reference.mins)
    np.testing.assert_array_equal(info.maxs, reference.maxs)
    assert info.crs is None


def test_header_arrays_are_read_only(tmp_path):
    info = validate_header(write_cloud(tmp_path / "c.las"), CFG)
    with pytest.raises(ValueError):
        info.scales[0] = 1.0


def test_las_1_0_is_accepted(tmp_path):
    path = write_cloud(tmp_path / "v10.las", point_format=1)
    patch(path, VERSION_MINOR, "<B", 0)
    assert validate_header(path, CFG).version == (1, 0)


def test_las_1_4_uses_64_bit_count_when_legacy_is_zero(tmp_path):
    path = write_cloud(tmp_path / "c.las", version="1.4", point_format=6)
    patch(path, LEGACY_COUNT, "<I", 0)
    patch(path, COUNT_64, "<Q", 1000)
    assert validate_header(path, CFG).point_count == 1000


def test_las_1_4_with_matching_legacy_count(tmp_path):
    path = write_cloud(tmp_path / "c.las", version="1.4", point_format=1)
    patch(path, LEGACY_COUNT, "<I", 1000)
    assert validate_header(path, CFG).point_count == 1000


def test_point_format_allowed_per_version(tmp_path):
    path = write_cloud(tmp_path / "c.las", version="1.3", point_format=3)
    patch(path, POINT_FORMAT, "<B", 5)  # allowed in 1.3; record length 34 is now too short for format 5
    with pytest.raises(InvalidPointCloud, match="record length 34 is shorter than the 63 bytes"):
        validate_header(path, CFG)
    patch(path, VERSION_MINOR, "<B", 1)
    with pytest.raises(InvalidPointCloud, match=r"point format 5 .* not allowed in LAS 1\.1"):
        validate_header(path, CFG)


def test_extra_bytes_make_longer_records_valid(tmp_path):
    header = laspy.LasHeader(version="1.4", point_format=6)
    header.add_extra_dim(laspy.ExtraBytesParams(name="reflectance", type=np.float32))
    las = laspy.LasData(header)
    xyz = cloud_xyz()
    las.x, las.y, las.z = xyz.T
    las.write(tmp_path / "extra.las")
    assert validate_header(tmp_path / "extra.las", CFG).record_length == 34


def test_point_count_cap_comes_from_config(tmp_path):
    path = write_cloud(tmp_path / "c.las")
    with pytest.raises(InvalidPointCloud, match="ingest.max_points = 999"):
        validate_header(path, IngestConfig(max_points=999))
    assert validate_header(path, IngestConfig(max_points=1000)).point_count == 1000


def test_extent_limits_come_from_config(tmp_path):
    path = write_cloud(tmp_path / "c.las")  # 10 x 8 x 6 m
    with pytest.raises(InvalidPointCloud, match="along x exceeds ingest.max_extent_m = 9.0"):
        validate_header(path, IngestConfig(max_extent_m=9.0))
    with pytest.raises(InvalidPointCloud, match="z extent 6.000 m is below ingest.min_z_extent_m = 7.0"):
        validate_header(path, IngestConfig(min_z_extent_m=7.0))
    assert validate_header(path, IngestConfig(min_z_extent_m=7.0), min_z_extent_m=0.0).point_count == 1000


def test_missing_file_is_invalid_point_cloud(tmp_path):
    with pytest.raises(InvalidPointCloud, match="cannot be read"):
        validate_header(tmp_path / "absent.las", CFG)


def test_crs_from_wkt_vlr(tmp_path):
    pyproj = pytest.importorskip("pyproj")
    header = laspy.LasHeader(version="1.4", point_format=6)
    header.add_crs(pyproj.CRS.from_epsg(28992))
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud_xyz().T
    las.write(tmp_path / "rd.laz")
    crs = validate_header(tmp_path / "rd.laz", CFG).crs
    assert crs is not None and "Amersfoort" in crs and pyproj.CRS.from_wkt(crs).to_epsg() == 28992


def test_crs_from_geokeys_vlr(tmp_path):
    pyproj = pytest.importorskip("pyproj")
    header = laspy.LasHeader(version="1.2", point_format=3)
    header.add_crs(pyproj.CRS.from_epsg(28992))
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud_xyz().T
    las.write(tmp_path / "rd.las")
    assert validate_header(tmp_path / "rd.las", CFG).crs == "EPSG:28992"


@settings(
    max_examples=examples(150), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(position=st.integers(0, 226), value=st.integers(0, 255))
def test_any_header_byte_mutation_is_accepted_or_rejected_cleanly(tmp_path, position, value):
    path = write_cloud(tmp_path / "fuzz.las")
    patch(path, position, "<B", value)
    try:
        validate_header(path, CFG)
    except InvalidPointCloud as error:
        assert str(error).startswith(str(path)) and "\n" not in str(error)


def test_scale_must_be_finite(tmp_path):
    path = write_cloud(tmp_path / "c.las")
    patch(path, SCALES + 8, "<d", float("inf"))
    with pytest.raises(InvalidPointCloud, match="y scale factor inf must be finite"):
        validate_header(path, CFG)

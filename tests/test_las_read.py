"""Reading valid clouds: coordinates equal laspy's, chunking invariance, hashing, trajectories."""

from __future__ import annotations

import hashlib

import laspy
import numpy as np
import pytest
from hostile_files import VERSION_MINOR, cloud_xyz, patch, write_cloud
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from hypothesis_profiles import examples

from app.config import IngestConfig
from app.errors import InvalidPointCloud, InvalidTrajectory
from app.io import find_trajectory, read_point_cloud, read_trajectory
from app.io.las import check_points

CFG = IngestConfig()


def laspy_xyz(path):
    las = laspy.read(path)
    return np.column_stack([las.x, las.y, las.z])


@pytest.mark.parametrize(("version", "point_format", "suffix"), [
    ("1.2", 0, ".las"), ("1.2", 3, ".laz"), ("1.3", 4, ".las"), ("1.3", 5, ".laz"), ("1.4", 6, ".las"),
    ("1.4", 7, ".las"), ("1.4", 8, ".laz"), ("1.4", 9, ".las"), ("1.4", 10, ".laz"),
])
def test_coordinates_equal_laspy(tmp_path, version, point_format, suffix):
    path = write_cloud(tmp_path / f"c{suffix}", version=version, point_format=point_format)
    cloud = read_point_cloud(path, CFG)
    assert cloud.xyz.dtype == np.float64 and cloud.xyz.shape == (1000, 3)
    np.testing.assert_array_equal(cloud.xyz, laspy_xyz(path))
    np.testing.assert_allclose(cloud.xyz, cloud_xyz(), atol=0.0005 + 1e-9)
    assert cloud.header.compressed is (suffix == ".laz")


def test_las_1_0_reads(tmp_path):
    path = write_cloud(tmp_path / "v10.las", point_format=1)
    patch(path, VERSION_MINOR, "<B", 0)
    cloud = read_point_cloud(path, CFG)
    assert cloud.header.version == (1, 0)
    np.testing.assert_allclose(cloud.xyz, cloud_xyz(), atol=0.0005 + 1e-9)


@pytest.mark.parametrize(("suffix", "chunk_points"),
                         [(".las", 1), (".las", 7), (".las", 999), (".las", 5000), (".laz", 7)])
def test_chunk_size_does_not_change_result(tmp_path, suffix, chunk_points):
    path = write_cloud(tmp_path / f"c{suffix}")
    chunked = read_point_cloud(path, IngestConfig(chunk_points=chunk_points)).xyz
    np.testing.assert_array_equal(chunked, laspy_xyz(path))


def test_sha256_is_of_the_file_bytes(tmp_path):
    path = write_cloud(tmp_path / "c.laz")
    assert read_point_cloud(path, CFG).sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_bounds_within_one_scale_step_are_accepted(tmp_path):
    path = write_cloud(tmp_path / "c.las")
    header_max_x = 10.0 - 0.0009  # the data reaches 10.0, less than one 1 mm step beyond
    patch(path, 179, "<d", header_max_x)
    assert read_point_cloud(path, CFG).xyz[:, 0].max() == pytest.approx(10.0)


@settings(
    max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(xyz=arrays(np.float64, st.tuples(st.integers(2, 300), st.just(3)),
                  elements=st.floats(-500.0, 500.0, allow_nan=False)),
       point_format=st.integers(0, 10))
def test_random_clouds_round_trip(tmp_path, xyz, point_format):
    xyz[:, 2] = np.linspace(0.0, 3.0, len(xyz))  # keep z tall enough to be a building
    path = write_cloud(tmp_path / "r.las", xyz, version="1.4", point_format=point_format)
    np.testing.assert_array_equal(read_point_cloud(path, CFG).xyz, laspy_xyz(path))


def test_fewer_points_than_header_is_an_error(tmp_path):
    path = write_cloud(tmp_path / "c.las")
    cloud = read_point_cloud(path, CFG)
    with pytest.raises(InvalidPointCloud, match="read 999 points but the header claims 1000"):
        check_points(path, cloud.xyz[:999], cloud.header, CFG, CFG.min_z_extent_m)


def test_corrupt_chunk_table_fails_fast_under_a_small_memory_limit(tmp_path):
    from hostile_files import laz_corrupt_chunk_table

    hostile = laz_corrupt_chunk_table(tmp_path)
    cfg = IngestConfig(laz_memory_limit_bytes=1024**3, laz_time_limit_s=20.0)
    with pytest.raises(InvalidPointCloud, match="could not be decoded"):
        read_point_cloud(hostile.path, cfg)


def test_decoder_time_limit(tmp_path):
    path = write_cloud(tmp_path / "c.laz")
    with pytest.raises(InvalidPointCloud, match="could not be decoded within ingest.laz_time_limit_s"):
        read_point_cloud(path, IngestConfig(laz_time_limit_s=0.01))


@pytest.mark.parametrize("input_suffix", [".las", ".laz"])
@pytest.mark.parametrize("trajectory_suffix", [".las", ".laz"])
def test_find_trajectory_beside_input(tmp_path, input_suffix, trajectory_suffix):
    cloud = write_cloud(tmp_path / f"scan{input_suffix}")
    assert find_trajectory(cloud) is None
    trajectory = write_cloud(tmp_path / f"scan.traj{trajectory_suffix}")
    assert find_trajectory(cloud) == trajectory


def test_read_flat_trajectory(tmp_path):
    positions = np.column_stack([np.linspace(0, 20, 50), np.linspace(0, 5, 50), np.full(50, 1.5)])
    path = write_cloud(tmp_path / "scan.traj.las", positions)
    np.testing.assert_allclose(read_trajectory(path, CFG), positions, atol=0.0005 + 1e-9)
    with pytest.raises(InvalidPointCloud, match="min_z_extent_m"):
        read_point_cloud(path, CFG)  # as a point cloud the same file is too flat


def test_bad_trajectory_raises_invalid_trajectory(tmp_path):
    path = tmp_path / "scan.traj.las"
    path.write_text("not a trajectory")
    with pytest.raises(InvalidTrajectory, match=r"^trajectory .*scan\.traj\.las: is not a LAS/LAZ file"):
        read_trajectory(path, CFG)

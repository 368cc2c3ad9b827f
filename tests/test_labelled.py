"""labelled.laz: every input point in order, raw coordinates kept, labels and storey set, atomic write."""

from __future__ import annotations

import os
import signal
import time

import laspy
import numpy as np
import pytest
from hostile_files import cloud_xyz, laz_corrupt_chunk_table, write_cloud
from laspy.vlrs.vlrlist import VLRList

from app.config import IngestConfig
from app.constants import NO_STOREY, STOREY_DIMENSION, LeafClass
from app.errors import InvalidPointCloud
from app.io import write_labelled
from app.io.labelled import FORMAT_14_FOR_LEGACY, SCAN_ANGLE_STEP_DEG, output_header
from app.io.las import open_point_cloud

CFG = IngestConfig()
N = 1000


def labels(n: int = N, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    codes = np.array([int(c) for c in LeafClass], dtype=np.uint8)
    return rng.choice(codes, n), rng.integers(NO_STOREY, 4, n).astype(np.int16)


def rich_input(path, point_format: int, version: str):
    """A cloud whose every standard dimension has non-zero values, plus one extra dimension."""
    header = laspy.LasHeader(version=version, point_format=point_format)
    header.scales, header.offsets = np.full(3, 0.001), np.array([1000.0, 2000.0, -5.0])
    header.add_extra_dim(laspy.ExtraBytesParams(name="reflectance", type=np.float32))
    header.vlrs.append(laspy.VLR("octonav-test", 7, "kept", b"payload"))
    las = laspy.LasData(header)
    las.x, las.y, las.z = (cloud_xyz() + header.offsets).T
    rng = np.random.default_rng(5)
    for name in las.point_format.dimension_names:
        if name in ("X", "Y", "Z", "reflectance"):
            continue
        dtype = las[name].dtype
        high = 2 if name in ("synthetic", "key_point", "withheld", "overlap", "scan_direction_flag",
                             "edge_of_flight_line") else 4 if name == "scanner_channel" else 8 \
            if name in ("return_number", "number_of_returns") else 30 if name == "classification" else 90
        las[name] = rng.integers(0, high, N).astype(dtype) if dtype.kind in "ui" else rng.uniform(0, 90, N)
    if point_format in (9, 10):
        # lazrs 0.8 does not round-trip the wave packet fields of formats 9/10 across scanner channels
        las.scanner_channel = np.zeros(N, np.uint8)
    las.reflectance = rng.uniform(0, 1, N).astype(np.float32)
    las.write(path)
    return laspy.read(path)


@pytest.mark.parametrize(("point_format", "version", "suffix"),
                         [(0, "1.2", ".las"), (1, "1.2", ".las"), (2, "1.2", ".las"), (3, "1.2", ".laz"),
                          (4, "1.3", ".las"), (5, "1.3", ".las"), (6, "1.4", ".las"), (8, "1.4", ".laz"),
                          (10, "1.4", ".las")])
def test_labelled_keeps_points_dimensions_and_order(tmp_path, point_format, version, suffix):
    source = rich_input(tmp_path / f"in{suffix}", point_format, version)
    classification, storey = labels()
    out = tmp_path / "labelled.laz"
    write_labelled(tmp_path / f"in{suffix}", out, classification, storey, CFG)
    result = laspy.read(out)
    assert result.header.are_points_compressed
    assert (result.header.version.major, result.header.version.minor) == (1, 4)
    assert result.point_format.id == FORMAT_14_FOR_LEGACY.get(point_format, point_format)
    np.testing.assert_array_equal(result.header.scales, source.header.scales)
    np.testing.assert_array_equal(result.header.offsets, source.header.offsets)
    for raw in ("X", "Y", "Z"):
        np.testing.assert_array_equal(result[raw], source[raw])
    np.testing.assert_array_equal(result.classification, classification)
    np.testing.assert_array_equal(result[STOREY_DIMENSION], storey)
    assert result[STOREY_DIMENSION].dtype == np.int16
    np.testing.assert_array_equal(result.reflectance, source.reflectance)
    shared = set(source.point_format.dimension_names) & set(result.point_format.dimension_names)
    for name in shared - {"classification"}:
        np.testing.assert_array_equal(result[name], source[name], err_msg=name)
    if point_format < 6:
        np.testing.assert_allclose(result.scan_angle * 0.006, source.scan_angle_rank, atol=0.003)
    assert any(v.user_id == "octonav-test" and v.record_data == b"payload" for v in result.header.vlrs)


def test_relabelling_a_labelled_file_reuses_storey(tmp_path):
    first, second = tmp_path / "first.laz", tmp_path / "second.las"
    write_cloud(tmp_path / "in.las")
    write_labelled(tmp_path / "in.las", first, *labels(seed=1), CFG)
    classification, storey = labels(seed=2)
    write_labelled(first, second, classification, storey, CFG)
    result = laspy.read(second)
    assert not result.header.are_points_compressed
    assert list(result.point_format.extra_dimension_names) == [STOREY_DIMENSION]
    np.testing.assert_array_equal(result[STOREY_DIMENSION], storey)
    np.testing.assert_array_equal(result.classification, classification)


def test_chunked_write_equals_single_chunk(tmp_path):
    write_cloud(tmp_path / "in.las")
    classification, storey = labels()
    write_labelled(tmp_path / "in.las", tmp_path / "one.las", classification, storey, CFG)
    write_labelled(tmp_path / "in.las", tmp_path / "many.las", classification, storey,
                   IngestConfig(chunk_points=7))
    one, many = laspy.read(tmp_path / "one.las"), laspy.read(tmp_path / "many.las")
    np.testing.assert_array_equal(one.points.array, many.points.array)


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_evlrs_are_copied(tmp_path, suffix):
    header = laspy.LasHeader(version="1.4", point_format=6)
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud_xyz().T
    las.evlrs = VLRList([laspy.VLR("octonav-test", 9, "evlr", b"x" * 100)])
    las.write(tmp_path / f"in{suffix}")
    write_labelled(tmp_path / f"in{suffix}", tmp_path / "out.laz", *labels(), CFG)
    evlrs = laspy.read(tmp_path / "out.laz").evlrs
    assert [(e.user_id, e.record_id, e.record_data) for e in evlrs] == [("octonav-test", 9, b"x" * 100)]


@pytest.mark.parametrize(("classification", "storey", "message"), [
    (np.ones(N - 1, np.uint8), np.zeros(N, np.int16), "classification must be uint8 of shape"),
    (np.ones(N, np.int32), np.zeros(N, np.int16), "classification must be uint8 of shape"),
    (np.ones(N, np.uint8), np.zeros(N, np.int32), "storey must be int16 of shape"),
])
def test_label_arrays_must_match_the_input(tmp_path, classification, storey, message):
    write_cloud(tmp_path / "in.las")
    with pytest.raises(ValueError, match=message):
        write_labelled(tmp_path / "in.las", tmp_path / "out.laz", classification, storey, CFG)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.las"]


def test_failed_decode_writes_nothing(tmp_path):
    source_dir, out_dir = tmp_path / "in", tmp_path / "out"
    source_dir.mkdir()
    out_dir.mkdir()
    hostile = laz_corrupt_chunk_table(source_dir)
    with pytest.raises(InvalidPointCloud, match="could not be decoded"):
        write_labelled(hostile.path, out_dir / "labelled.laz", *labels(), CFG)
    assert list(out_dir.iterdir()) == []


def test_existing_output_survives_a_failed_write(tmp_path):
    out = tmp_path / "labelled.laz"
    out.write_bytes(b"previous result")
    hostile = laz_corrupt_chunk_table(tmp_path)
    with pytest.raises(InvalidPointCloud):
        write_labelled(hostile.path, out, *labels(), CFG)
    assert out.read_bytes() == b"previous result"


def reference_labelled(source, destination, classification, storey, chunk_points):
    """Decode ``source`` again in this process, copy it dimension by dimension (laspy's copy_fields_from)."""
    with laspy.open(source) as reader:
        header = output_header(reader.header)
        with laspy.open(destination, mode="w", header=header, do_compress=True) as writer:
            written = 0
            for chunk in reader.chunk_iterator(chunk_points):
                points = laspy.ScaleAwarePointRecord.zeros(len(chunk), header=header)
                points.copy_fields_from(chunk)
                if reader.header.point_format.id < 6:
                    points.scan_angle = np.rint(chunk.scan_angle_rank / SCAN_ANGLE_STEP_DEG).astype(np.int16)
                points.classification = classification[written:written + len(chunk)]
                points[STOREY_DIMENSION] = storey[written:written + len(chunk)]
                writer.write_points(points)
                written += len(chunk)


def child_is_running(pid: int) -> bool:
    """True while ``pid`` is an unreaped, running child of this process; ChildProcessError once reaped."""
    return os.waitpid(pid, os.WNOHANG) == (0, 0)


#: LAZ inputs beyond one per LAS version run in make test only (a decoder child each, about a second)
SLOW = pytest.mark.slow


@pytest.mark.parametrize(("point_format", "version", "suffix"),
                         [(0, "1.2", ".las"), pytest.param(1, "1.2", ".laz", marks=SLOW), (3, "1.2", ".laz"),
                          (5, "1.3", ".laz"), pytest.param(6, "1.4", ".laz", marks=SLOW), (7, "1.4", ".las"),
                          pytest.param(8, "1.4", ".laz", marks=SLOW), (10, "1.4", ".laz")])
def test_open_reader_writes_what_a_second_decode_writes(tmp_path, point_format, version, suffix):
    source_path = tmp_path / f"in{suffix}"
    rich_input(source_path, point_format, version)
    if point_format == 7:  # an input that already has the storey dimension
        write_labelled(source_path, tmp_path / "labelled_once.las", *labels(seed=9), CFG)
        source_path = tmp_path / "labelled_once.las"
    classification, storey = labels()
    cfg = IngestConfig(chunk_points=300)  # several kept chunks
    with open_point_cloud(source_path, cfg) as source:
        assert (source.decoder_pid is not None) is (suffix == ".laz")
        source.write_labelled(tmp_path / "kept.laz", classification, storey)
    reference_labelled(source_path, tmp_path / "decoded_again.laz", classification, storey, 300)
    assert (tmp_path / "kept.laz").read_bytes() == (tmp_path / "decoded_again.laz").read_bytes()
    kept = laspy.read(tmp_path / "kept.laz")
    assert len(kept.points) == N
    assert kept.point_format.id == FORMAT_14_FOR_LEGACY.get(point_format, point_format)


def test_decoder_child_ends_when_the_reader_closes_without_writing(tmp_path):
    write_cloud(tmp_path / "in.laz")
    with open_point_cloud(tmp_path / "in.laz", CFG) as source:
        pid = source.decoder_pid
        assert child_is_running(pid)
    with pytest.raises(ChildProcessError):
        child_is_running(pid)


def test_decoder_child_ends_on_an_exception_in_the_block(tmp_path):
    write_cloud(tmp_path / "in.laz")
    with pytest.raises(KeyError), open_point_cloud(tmp_path / "in.laz", CFG) as source:
        pid = source.decoder_pid
        raise KeyError("a stage failed")
    with pytest.raises(ChildProcessError):
        child_is_running(pid)


def test_one_reader_writes_twice_and_then_ends_its_child(tmp_path):
    write_cloud(tmp_path / "in.laz")
    with open_point_cloud(tmp_path / "in.laz", CFG) as source:
        pid = source.decoder_pid
        for seed, name in ((1, "a.laz"), (2, "b.las")):
            classification, storey = labels(seed=seed)
            source.write_labelled(tmp_path / name, classification, storey)
            np.testing.assert_array_equal(laspy.read(tmp_path / name).classification, classification)
        assert child_is_running(pid)
    with pytest.raises(ChildProcessError):
        child_is_running(pid)


@pytest.mark.slow  # sleeps past the time limit of a phase
def test_time_limit_applies_per_phase_not_to_the_wait(tmp_path):
    write_cloud(tmp_path / "in.laz")
    cfg = IngestConfig(laz_time_limit_s=2.0)
    with open_point_cloud(tmp_path / "in.laz", cfg) as source:
        time.sleep(2.5)  # the pipeline runs longer than one phase may take
        source.write_labelled(tmp_path / "out.laz", *labels())
    assert len(laspy.read(tmp_path / "out.laz").points) == N


def test_killed_decoder_child_gives_invalid_point_cloud_and_writes_nothing(tmp_path):
    source_dir, out_dir = tmp_path / "in", tmp_path / "out"
    source_dir.mkdir()
    out_dir.mkdir()
    write_cloud(source_dir / "in.laz")
    with open_point_cloud(source_dir / "in.laz", CFG) as source:
        os.kill(source.decoder_pid, signal.SIGKILL)
        with pytest.raises(InvalidPointCloud, match="could not be written .decoder killed by SIGKILL"):
            source.write_labelled(out_dir / "labelled.laz", *labels())
    assert list(out_dir.iterdir()) == []


def test_corrupt_laz_fails_fast_when_opened(tmp_path):
    hostile = laz_corrupt_chunk_table(tmp_path)
    start = time.perf_counter()
    with pytest.raises(InvalidPointCloud, match="could not be decoded"), open_point_cloud(hostile.path, CFG):
        pass
    assert time.perf_counter() - start < 10.0

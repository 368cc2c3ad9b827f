"""labelled.laz written in the background of a block: complete after the block, nothing after a failure."""

from __future__ import annotations

import os
import signal

import laspy
import numpy as np
import pytest
from hostile_files import cloud_xyz, write_cloud

from app.config import IngestConfig
from app.constants import NO_STOREY, STOREY_DIMENSION, LeafClass
from app.errors import InvalidPointCloud
from app.io.las import open_point_cloud

CFG = IngestConfig()


def labels(n: int, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    codes = np.array([int(c) for c in LeafClass], dtype=np.uint8)
    return rng.choice(codes, n), rng.integers(NO_STOREY, 4, n).astype(np.int16)


def reaped(pid: int) -> bool:
    """True once ``pid`` (a child of this process) has exited and been waited for."""
    try:
        os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return True
    return False


@pytest.mark.parametrize("suffix", [".laz", ".las"])
def test_output_appears_complete_only_when_the_block_ends(tmp_path, suffix):
    source_path = write_cloud(tmp_path / f"in{suffix}")
    n = len(cloud_xyz())
    classification, storey = labels(n)
    out = tmp_path / "out" / "labelled.laz"
    out.parent.mkdir()
    with open_point_cloud(source_path, CFG) as source:
        with source.writing_labelled(out, classification, storey):
            # the caller may reuse its label arrays at once: they were handed over on entry
            classification_sent, storey_sent = classification.copy(), storey.copy()
            classification[:], storey[:] = 0, 0
            assert not out.exists()
        assert out.exists()
    written, original = laspy.read(out), laspy.read(source_path)
    np.testing.assert_array_equal(written.classification, classification_sent)
    np.testing.assert_array_equal(written[STOREY_DIMENSION], storey_sent)
    for axis in "XYZ":
        np.testing.assert_array_equal(written[axis], original[axis])
    assert [p.name for p in out.parent.iterdir()] == ["labelled.laz"]


def test_background_write_equals_a_plain_write(tmp_path):
    source_path = write_cloud(tmp_path / "in.laz", point_format=7, version="1.4")
    classification, storey = labels(len(cloud_xyz()), seed=8)
    with open_point_cloud(source_path, CFG) as source:
        source.write_labelled(tmp_path / "plain.laz", classification, storey)
        with source.writing_labelled(tmp_path / "background.laz", classification, storey):
            pass
    plain, background = laspy.read(tmp_path / "plain.laz"), laspy.read(tmp_path / "background.laz")
    np.testing.assert_array_equal(plain.points.array, background.points.array)


def test_an_error_in_the_block_ends_the_child_and_writes_nothing(tmp_path):
    source_path = write_cloud(tmp_path / "in.laz")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    with pytest.raises(KeyError), open_point_cloud(source_path, CFG) as source:
        pid = source.decoder_pid
        with source.writing_labelled(out_dir / "labelled.laz", *labels(len(cloud_xyz()))):
            raise KeyError("the graph stage failed")
    assert reaped(pid)
    assert list(out_dir.iterdir()) == []


def test_a_child_killed_during_the_block_fails_at_its_end_and_writes_nothing(tmp_path):
    source_path = write_cloud(tmp_path / "in.laz")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    with open_point_cloud(source_path, CFG) as source:
        # stopped first, so the child cannot finish the (small) write before it is killed
        os.kill(source.decoder_pid, signal.SIGSTOP)
        with pytest.raises(InvalidPointCloud, match="could not be written .decoder killed by SIGKILL"):
            with source.writing_labelled(out_dir / "labelled.laz", *labels(len(cloud_xyz()))):
                os.kill(source.decoder_pid, signal.SIGKILL)
    assert list(out_dir.iterdir()) == []


def test_labels_of_the_wrong_length_are_refused_before_anything_starts(tmp_path):
    source_path = write_cloud(tmp_path / "in.laz")
    classification, storey = labels(len(cloud_xyz()) - 1)
    with open_point_cloud(source_path, CFG) as source:
        with pytest.raises(ValueError, match="classification must be uint8"):
            with source.writing_labelled(tmp_path / "labelled.laz", classification, storey):
                pytest.fail("the block must not run")
        # the child is still usable: nothing was sent to it
        source.write_labelled(tmp_path / "labelled.laz", *labels(len(cloud_xyz())))
    assert len(laspy.read(tmp_path / "labelled.laz").points) == len(cloud_xyz())

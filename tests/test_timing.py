"""The build context: seconds and peak resident memory per stage."""

from __future__ import annotations

import numpy as np
import pytest

from app.timing import MIB, BuildContext, peak_rss_bytes, reset_peak_rss, rss_bytes

pytestmark = pytest.mark.skipif(rss_bytes() is None, reason="needs /proc/self/status (Linux)")


def touch(megabytes: int) -> int:
    """Allocate and write ``megabytes`` MiB (so they are resident), then free them; returns a checksum."""
    block = np.ones(megabytes * MIB // 8)
    return int(block[:: 4096 // 8].sum())


def test_a_stage_records_the_memory_it_used_and_the_next_stage_starts_afresh() -> None:
    ctx = BuildContext()
    with ctx.stage("big"):
        touch(300)
    with ctx.stage("small"):
        touch(1)
    big, small = ctx.peak_rss_b["big"], ctx.peak_rss_b["small"]
    assert big >= 300 * MIB
    if ctx.peak_reset:  # the high-water mark was reset before "small": it did not inherit big's peak
        assert small < big - 200 * MIB
    else:
        assert small >= big


def test_a_stage_inside_another_counts_towards_both() -> None:
    ctx = BuildContext()
    with ctx.stage("outer"):
        touch(250)
        with ctx.stage("inner"):
            touch(1)
        touch(1)
    assert ctx.peak_rss_b["outer"] >= 250 * MIB
    assert ctx.peak_rss_b["outer"] >= ctx.peak_rss_b["inner"]


def test_memory_summary_gives_megabytes_and_bytes_per_point() -> None:
    ctx = BuildContext()
    ctx.peak_rss_b = {"read": 100 * MIB, "octree": 300 * MIB}
    memory = ctx.memory_summary(1_000_000, other_peak_b=50 * MIB)
    assert memory["peak_rss_mb"] == {"read": 100.0, "octree": 300.0}
    assert memory["process_peak_rss_mb"] == 300.0 and memory["decoder_peak_rss_mb"] == 50.0
    assert memory["bytes_per_point"] == pytest.approx(350 * MIB / 1e6, abs=0.1)
    assert ctx.memory_summary(0)["bytes_per_point"] is None


def test_peak_is_at_least_the_current_resident_set() -> None:
    reset_peak_rss()
    peak, now = peak_rss_bytes(), rss_bytes()
    assert peak is not None and now is not None and peak >= now * 0.9
    assert peak_rss_bytes(2**22 + 12345) is None  # no such process

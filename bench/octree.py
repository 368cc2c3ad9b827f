"""Benchmark of the octree stages: read -> encode -> sort -> full + empty leaves -> neighbours -> COPY.

Run ``python bench/octree.py [--points N]``; prints a table and writes ``bench/results/octree.json``.
Targets: octree build (read -> full + empty leaves) >= 2 M points/s, COPY >= 300 k leaf rows/s, peak
memory of read -> full + empty leaves <= 150 bytes/point.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import laspy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.config import IngestConfig, OctreeConfig  # noqa: E402
from app.errors import OctonavError  # noqa: E402
from app.io.las import read_point_cloud  # noqa: E402
from app.octree import build_full_leaves, empty_leaves, frame_for  # noqa: E402
from app.octree.build import _point_codes  # noqa: E402
from app.octree.morton import sort_codes  # noqa: E402
from app.octree.neighbours import concatenated_leaves, face_neighbours, full_face_neighbours  # noqa: E402
from app.octree.types import Octree  # noqa: E402
from app.synth import generate, large_spec  # noqa: E402
from app.timing import BuildContext  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "octree.json"
TARGET_BUILD_POINTS_PER_S = 2_000_000
TARGET_COPY_ROWS_PER_S = 300_000
TARGET_PEAK_BYTES_PER_POINT = 150
T = TypeVar("T")


def synthetic_building(n_points: int, seed: int) -> np.ndarray:
    """(n, 3) float64 points of an ``app.synth`` building with about ``n_points`` points (random order)."""
    spec = dataclasses.replace(large_spec(n_points, seed=seed), write_trajectory=False)
    return generate(spec).points


def write_cloud(path: Path, xyz: np.ndarray) -> None:
    """LAS 1.4 point format 6; compressed when ``path`` ends in ``.laz``."""
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.full(3, 0.001)
    header.offsets = np.floor(xyz.min(axis=0))
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.write(path)


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (the LAZ decoder runs in a child)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def timed(timings: dict[str, dict[str, float]], name: str, func: Callable[[], T]) -> T:
    """Run ``func``; record wall-clock and CPU seconds (CPU is the fairer figure on a shared machine)."""
    wall, cpu = time.perf_counter(), _cpu_s()
    result = func()
    timings[name] = {"wall_s": time.perf_counter() - wall, "cpu_s": _cpu_s() - cpu}
    return result


def copy_leaves(octree: Octree, n_points: int) -> dict[str, float] | str:
    """Seconds to store the building's leaves with the repository's COPY, or why it was skipped.

    The benchmark building is removed again afterwards (its leaves cascade), so the database is left as found.
    """
    try:
        from sqlalchemy import delete

        from app.db import tables
        from app.db.connection import transaction
        from app.db.migrate import upgrade_head
        from app.db.repository import save_building
        from app.db.settings import database_url

        url = database_url()
        upgrade_head(url)
    except (ImportError, OctonavError) as error:
        return f"skipped: {type(error).__name__}: {error}"
    ctx = BuildContext()
    start = time.perf_counter()
    building_id = save_building(
        url,
        name="octree benchmark",
        organisation="octonav-bench",
        source_sha256="0" * 64,
        point_count=n_points,
        origin_xyz=(0.0, 0.0, 0.0),
        rotation_deg=0.0,
        octree=octree,
        ctx=ctx,
    )
    seconds = time.perf_counter() - start
    with transaction(url) as connection:
        connection.execute(delete(tables.buildings).where(tables.buildings.c.id == building_id))
    return {
        "save_s": seconds,
        "copy_s": ctx.timings_s["db: COPY leaves"],
        "index_s": ctx.timings_s["db: index leaves"],
    }


def run(n_points: int, seed: int, with_copy: bool) -> dict[str, Any]:
    cfg = OctreeConfig()
    with tempfile.TemporaryDirectory(prefix="octonav-bench-") as scratch:
        las_path, laz_path = Path(scratch) / "building.las", Path(scratch) / "building.laz"
        xyz = synthetic_building(n_points, seed)
        write_cloud(las_path, xyz)
        write_cloud(laz_path, xyz)
        del xyz
        t: dict[str, dict[str, float]] = {}
        # LAZ decoding is bound by lazrs (and runs sandboxed in a child): timed apart from the octree
        timed(t, "read LAZ", lambda: read_point_cloud(laz_path, IngestConfig()))
        tracemalloc.start()
        cloud = timed(t, "read", lambda: read_point_cloud(las_path, IngestConfig()))
        xyz_local = cloud.xyz - cloud.xyz.min(axis=0)
        n = xyz_local.shape[0]
        frame = frame_for(
            xyz_local.min(axis=0), xyz_local.max(axis=0), leaf_size_m=cfg.leaf_size_m, max_depth=cfg.max_depth
        )
        full, point_leaf = timed(
            t,
            "full leaves",
            lambda: build_full_leaves(xyz_local, frame, min_points_per_leaf=cfg.min_points_per_leaf),
        )
        empty = timed(t, "empty leaves", lambda: empty_leaves(full.codes, frame.depth))
        peak_bytes = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        point_codes = timed(t, "encode (5 cm cell keys)", lambda: _point_codes(xyz_local, frame))
        timed(t, "sort keys", lambda: sort_codes(point_codes, frame.depth))
        octree = Octree(frame=frame, full=full, empty=empty, point_leaf=point_leaf)
        leaf_codes, leaf_levels = concatenated_leaves(octree)
        edges = timed(
            t, "neighbours (all leaves)", lambda: face_neighbours(leaf_codes, leaf_levels, frame.depth)
        )
        timed(t, "neighbours (full, same level)", lambda: full_face_neighbours(full.codes))
        copy = copy_leaves(octree, n) if with_copy else "skipped: --no-copy"
    n_leaves = len(full) + len(empty)

    def total(kind: str, *stages: str) -> float:
        return sum(t[stage][kind] for stage in stages)

    build, floor = ("read", "full leaves", "empty leaves"), ("read", "encode (5 cm cell keys)", "sort keys")
    build_laz = ("read LAZ", "full leaves", "empty leaves")
    result: dict[str, Any] = {
        "points": n,
        "source": "app.synth.large_spec, LAS 1.4 format 6",
        "depth": frame.depth,
        "full_leaves": len(full),
        "empty_leaves": len(empty),
        "face_edges": len(edges),
        "timings": t,
        "build_read_to_leaves": {kind: total(kind, *build) for kind in ("wall_s", "cpu_s")},
        "floor_read_keys_sort": {kind: total(kind, *floor) for kind in ("wall_s", "cpu_s")},
        "build_laz_to_leaves": {kind: total(kind, *build_laz) for kind in ("wall_s", "cpu_s")},
        "peak_traced_bytes_per_point": peak_bytes / n,
        "max_rss_bytes_per_point": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / n,
        "neighbour_leaves": n_leaves,
        "load_average_1min": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "machine": f"{platform.processor() or platform.machine()}, python {platform.python_version()}",
    }
    for key in ("build_read_to_leaves", "floor_read_keys_sort", "build_laz_to_leaves"):
        result[key].update({f"points_per_{kind}": n / result[key][kind] for kind in ("wall_s", "cpu_s")})
    if isinstance(copy, dict):
        result.update(
            copy, copy_rows_per_s=n_leaves / copy["copy_s"], save_rows_per_s=n_leaves / copy["save_s"]
        )
    else:
        result["copy"] = copy
    return result


def _line(name: str, times: dict[str, float], count: int, unit: str, note: str = "") -> None:
    rates = "  ".join(f"{count / times[kind] / 1e6:7.2f}" for kind in ("wall_s", "cpu_s"))
    print(f"{name:34s} {times['wall_s']:8.3f} {times['cpu_s']:8.3f}  {rates} {unit}{note}")


def report(result: dict[str, Any]) -> bool:
    """Print the table; True when every target is met."""
    n = result["points"]
    print(
        f"{n:,} points ({result['source']}), depth {result['depth']}, {result['full_leaves']:,} full + "
        f"{result['empty_leaves']:,} empty leaves, {result['face_edges']:,} face edges; "
        f"load average {result['load_average_1min']:.1f} on {result['cpus']} CPUs"
    )
    print(f"{'stage':34s} {'wall s':>8s} {'cpu s':>8s}  {'wall':>7s}  {'cpu':>7s} rate")
    for name, times in result["timings"].items():
        if name == "neighbours (all leaves)":
            _line(name, times, result["neighbour_leaves"], "M leaves/s")
        elif "neighbours" in name:
            _line(name, times, result["full_leaves"], "M leaves/s")
        else:
            _line(name, times, n, "M points/s")
    build = result["build_read_to_leaves"]
    met = [build["points_per_wall_s"] >= TARGET_BUILD_POINTS_PER_S]
    verdict = "ok" if met[-1] else "BELOW TARGET (wall)"
    _line("build: read -> full + empty", build, n, "M points/s", f"  target >= 2: {verdict}")
    _line("build from LAZ (lazrs-bound)", result["build_laz_to_leaves"], n, "M points/s", "  (reported)")
    _line("floor: read + cell keys + sort", result["floor_read_keys_sort"], n, "M points/s")
    if "copy_s" in result:
        met.append(result["copy_rows_per_s"] >= TARGET_COPY_ROWS_PER_S)
        verdict = "ok" if met[-1] else "BELOW TARGET"
        print(
            f"{'COPY leaves (binary COPY)':34s} {result['copy_s']:8.3f} {'':8s}  "
            f"{result['copy_rows_per_s'] / 1e3:7.0f} k rows/s  target >= 300: {verdict}"
        )
        print(
            f"{'save_building (COPY + indexes)':34s} {result['save_s']:8.3f} {'':8s}  "
            f"{result['save_rows_per_s'] / 1e3:7.0f} k rows/s  (index builds {result['index_s']:.2f} s)"
        )
    else:
        print(f"COPY leaves: {result['copy']}")
    peak = result["peak_traced_bytes_per_point"]
    met.append(peak <= TARGET_PEAK_BYTES_PER_POINT)
    verdict = "ok" if met[-1] else "ABOVE TARGET"
    print(
        f"peak memory read -> leaves: {peak:.0f} B/point traced (target <= 150: {verdict}); "
        f"process max RSS {result['max_rss_bytes_per_point']:.0f} B/point (includes generating the "
        "building)"
    )
    return all(met)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5_000_000, help="points of the synthetic building")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-copy", action="store_true", help="skip the database COPY")
    args = parser.parse_args()
    result = run(args.points, args.seed, with_copy=not args.no_copy)
    met = report(result)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {RESULTS}")
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())

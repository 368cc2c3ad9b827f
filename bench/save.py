"""The database save of a processed building against a plain COPY of the same rows.

The floor is a binary COPY of the building's leaf and graph rows into unindexed temporary tables
(:func:`app.db.repository.copy_unindexed`); the save is :func:`app.db.repository.save_building` (the leaves'
and the graph's partitions loaded and indexed, then one transaction for the building row, storeys, stairs and
rasters that swaps the partitions in, and the old ones dropped). Both run ``--repeat`` times alternately on
the same rows, in a scratch database of the configured cluster that is dropped at the end: the first save is
a new building, the others replace it. Target: save <= 1.5 x floor (median ratio). Writes
``bench/results/save.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import psycopg
from rich.console import Console
from sqlalchemy.engine import make_url

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app import pipeline  # noqa: E402
from app.db import repository  # noqa: E402
from app.db.connection import engine_for  # noqa: E402
from app.db.migrate import upgrade_head  # noqa: E402
from app.db.settings import database_url  # noqa: E402
from app.synth import generate, large_spec, write_scan  # noqa: E402
from app.timing import BuildContext  # noqa: E402

RESULTS = Path(__file__).parent / "results"
SCRATCH_DATABASE = "octonav_bench_save"
#: target: the whole save within this factor of a plain COPY of the same rows
TARGET_RATIO = 1.5


def scratch_database(url: str) -> str:
    """URL of a fresh, migrated :data:`SCRATCH_DATABASE` in the cluster of ``url``."""
    admin = make_url(url).set(database="postgres").render_as_string(hide_password=False)
    with psycopg.connect(admin, autocommit=True) as connection:
        connection.execute(f'DROP DATABASE IF EXISTS "{SCRATCH_DATABASE}" WITH (FORCE)')
        connection.execute(f'CREATE DATABASE "{SCRATCH_DATABASE}"')
    scratch = make_url(url).set(database=SCRATCH_DATABASE).render_as_string(hide_password=False)
    upgrade_head(scratch)
    return scratch


def drop_scratch(url: str, scratch: str) -> None:
    engine_for(scratch).dispose()
    admin = make_url(url).set(database="postgres").render_as_string(hide_password=False)
    with psycopg.connect(admin, autocommit=True) as connection:
        connection.execute(f'DROP DATABASE IF EXISTS "{SCRATCH_DATABASE}" WITH (FORCE)')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=2_000_000, help="points of the synthetic building")
    parser.add_argument("--repeat", type=int, default=3, help="floor + save pairs; the median ratio counts")
    parser.add_argument("--db", default=None, help="database URL of the cluster (default: the configured)")
    args = parser.parse_args()
    console = Console()
    with tempfile.TemporaryDirectory() as tmp:
        scan_path = Path(tmp) / "large.laz"
        write_scan(generate(large_spec(args.points)), scan_path)
        result = pipeline.process(scan_path, None)
    octree, enrichment, graph = result.octree, result.enrichment, result.graph
    labels = {
        "leaf_class": enrichment.leaf_class,
        "leaf_storey": enrichment.leaf_storey,
        "leaf_normals": enrichment.leaf_normals,
    }
    url = database_url(args.db)
    scratch = scratch_database(url)
    runs = []
    try:
        for run_index in range(args.repeat):
            start = time.perf_counter()
            rows = repository.copy_unindexed(scratch, octree, graph=graph, **labels)
            floor_s = time.perf_counter() - start
            ctx = BuildContext()
            start = time.perf_counter()
            repository.save_building(
                scratch,
                name="bench",
                organisation="bench",
                source_sha256=result.summary["input"]["sha256"],
                point_count=result.summary["input"]["point_count"],
                origin_xyz=result.frame.origin.tolist(),
                rotation_deg=result.summary["frame"]["rotation_deg"],
                octree=octree,
                storeys=result.summary["storeys"],
                stairs=result.summary["stairs"],
                summary=result.summary,
                graph=graph,
                ctx=ctx,
                **labels,
            )
            save_s = time.perf_counter() - start
            runs.append({"floor_s": floor_s, "save_s": save_s, "ratio": save_s / floor_s,
                         "save_stages_s": dict(ctx.timings_s)})
            stages = "  ".join(f"{name} {seconds:.2f}" for name, seconds in ctx.timings_s.items())
            console.print(f"run {run_index + 1}: plain COPY {floor_s:.2f} s, save {save_s:.2f} s "
                          f"(ratio {save_s / floor_s:.2f}; {stages})")
    finally:
        drop_scratch(url, scratch)
    median = sorted(runs, key=lambda run: run["ratio"])[len(runs) // 2]
    ratio = median["ratio"]
    console.print(
        f"{rows:,} rows ({len(octree.full):,} full + {len(octree.empty):,} empty leaves, {graph.n_nodes:,} "
        f"nodes, {graph.n_edges:,} edges): save {median['save_s']:.2f} s, plain COPY "
        f"{median['floor_s']:.2f} s, {rows / median['save_s']:,.0f} rows/s"
    )
    console.print(f"save / plain COPY = {ratio:.2f} (median; target <= {TARGET_RATIO:g}: "
                  f"{'met' if ratio <= TARGET_RATIO else 'MISSED'})")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "save.json").write_text(json.dumps(
        {"points": result.summary["input"]["point_count"], "rows": rows, "full_leaves": len(octree.full),
         "empty_leaves": len(octree.empty), "graph_nodes": graph.n_nodes, "graph_edges": graph.n_edges,
         "median": median, "runs": runs, "target_ratio": TARGET_RATIO}, indent=2))
    return 0 if ratio <= TARGET_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())

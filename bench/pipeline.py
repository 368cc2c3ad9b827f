"""Whole ``octonav process`` on a large synthetic building against the read-and-sort floor.

The floor is what any tool must pay: read the file and sort its leaf-size cell keys. Both are measured in the
same run on the same file, ``--repeat`` times alternately; the target is ``process <= 3 x floor`` (median
ratio). Per-stage timings come from the pipeline's BuildContext; CPU seconds include the LAZ decoder child.
Writes ``bench/results/pipeline.json``.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from app import pipeline
from app.config import PipelineConfig
from app.io.las import read_point_cloud
from app.octree import morton
from app.progress import step_progress
from app.synth import generate, large_spec, write_scan
from app.timing import BuildContext

RESULTS = Path(__file__).parent / "results"


def read_and_sort_floor(path: Path, config: PipelineConfig) -> float:
    """Seconds to read ``path`` and sort its cell keys at the configured leaf size."""
    start = time.perf_counter()
    xyz = read_point_cloud(path, config.ingest).xyz
    ijk = ((xyz - xyz.min(axis=0)) / config.octree.leaf_size_m).astype(np.int32)
    np.sort(morton.encode(ijk))
    return time.perf_counter() - start


def cpu_s() -> float:
    """CPU seconds of this process (all threads) and of its reaped children (the LAZ decoder)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


#: product target: the whole process within this factor of the read-and-sort floor
TARGET_RATIO = 3.0
#: enrichment (alignment through obstacles) of a 5 M-point building [s]
TARGET_ENRICHMENT_S = 3.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=5_000_000)
    parser.add_argument(
        "--repeat", type=int, default=3, help="floor + process pairs; the median ratio counts"
    )
    args = parser.parse_args()
    console = Console()
    config = PipelineConfig()
    runs = []
    with tempfile.TemporaryDirectory() as tmp, step_progress("runs", args.repeat) as advance:
        scan_path = Path(tmp) / "large.laz"
        write_scan(generate(large_spec(args.points)), scan_path)
        for run_index in range(args.repeat):
            cpu_start = cpu_s()
            floor_s = read_and_sort_floor(scan_path, config)
            floor_cpu_s = cpu_s() - cpu_start
            ctx = BuildContext(stage_order=pipeline.STAGES)
            cpu_start, start = cpu_s(), time.perf_counter()
            result = pipeline.process(scan_path, Path(tmp) / "out", config=config, ctx=ctx)
            total_s, total_cpu_s = time.perf_counter() - start, cpu_s() - cpu_start
            runs.append(
                {
                    "stages_s": dict(ctx.timings_s),
                    "process_s": total_s,
                    "floor_s": floor_s,
                    "process_cpu_s": total_cpu_s,
                    "floor_cpu_s": floor_cpu_s,
                    "ratio": total_s / floor_s,
                }
            )
            advance(f"run {run_index + 1}: process / floor = {total_s / floor_s:.2f}")
    n = result.summary["input"]["point_count"]
    median = sorted(runs, key=lambda run: run["ratio"])[len(runs) // 2]
    stages_s = median["stages_s"]
    enrichment_s = sum(stages_s[s] for s in ("align", "normals", "storeys", "walls", "stairs", "obstacles"))
    table = Table(title=f"octonav process, {n:,} points (median of {len(runs)} runs)")
    table.add_column("stage")
    table.add_column("s", justify="right")
    table.add_column("points/s", justify="right")
    for stage, seconds in stages_s.items():
        table.add_row(stage, f"{seconds:.3f}", f"{n / seconds:,.0f}" if seconds else "-")
    table.add_row("[bold]enrichment (align..obstacles)", f"{enrichment_s:.3f}", f"{n / enrichment_s:,.0f}")
    for label, seconds in (
        ("process total", median["process_s"]),
        ("floor: read + sort cell keys", median["floor_s"]),
    ):
        table.add_row(f"[bold]{label}", f"{seconds:.3f}", f"{n / seconds:,.0f}")
    console.print(table)
    for run in runs:
        console.print(
            f"process {run['process_s']:.2f} s (CPU {run['process_cpu_s']:.2f} s), "
            f"floor {run['floor_s']:.2f} s (CPU {run['floor_cpu_s']:.2f} s): ratio {run['ratio']:.2f}"
        )
    ratio = median["ratio"]
    console.print(
        f"process / floor = {ratio:.2f} (median; target <= {TARGET_RATIO:g}: "
        f"{'met' if ratio <= TARGET_RATIO else 'MISSED'})"
    )
    console.print(
        f"enrichment = {enrichment_s:.2f} s (target <= {TARGET_ENRICHMENT_S:g} s: "
        f"{'met' if enrichment_s <= TARGET_ENRICHMENT_S else 'MISSED'})"
    )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "pipeline.json").write_text(
        json.dumps(
            {
                "points": n,
                "stages_s": stages_s,
                "enrichment_s": enrichment_s,
                "process_s": median["process_s"],
                "floor_s": median["floor_s"],
                "ratio": ratio,
                "runs": runs,
            },
            indent=2,
        )
    )
    return 0 if ratio <= TARGET_RATIO and enrichment_s <= TARGET_ENRICHMENT_S else 1


if __name__ == "__main__":
    raise SystemExit(main())

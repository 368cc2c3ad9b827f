"""Benchmark of the navigation graph build on a synthetic building of about 5 M points.

Run ``python bench/graph.py [--points N] [--repeat R]``: generates ``app.synth.large_spec``, runs the
pipeline stages up to enrichment in process (octree, normals, storeys, walls, stairs, obstacles), then times
``build_graph`` (best of ``--repeat``). Prints a table and writes ``bench/results/graph.json``.
Targets: build <= 2 s; floor nodes >= 5x fewer than a uniform leaf-size grid of the same standable area.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app import pipeline  # noqa: E402
from app.config import GraphConfig, PipelineConfig  # noqa: E402
from app.graph.build import build_graph  # noqa: E402
from app.graph.types import NODE_FLOOR, NODE_STAIR  # noqa: E402
from app.octree.build import build_octree  # noqa: E402
from app.synth import generate, large_spec  # noqa: E402
from app.timing import BuildContext  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "graph.json"
TARGET_BUILD_S = 2.0
TARGET_NODE_RATIO = 5.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    scan = generate(large_spec(args.points, seed=args.seed))
    # the building is generated axis-aligned and unrotated, so the local frame is the cloud shifted by its
    # minimum; the alignment stage is not what this benchmark measures
    origin = scan.points.min(axis=0)
    config = PipelineConfig()
    octree = build_octree(scan.points - origin, config.octree)
    ctx = BuildContext()
    enrichment = pipeline.enrich(
        octree, scan.trajectory - origin if scan.trajectory.size else None, config, ctx
    )
    stairs = enrichment.stairs

    seconds = []
    for _ in range(max(1, args.repeat)):
        start = time.perf_counter()
        graph = build_graph(
            octree,
            enrichment.leaf_class,
            enrichment.storeys.storeys,
            stairs.flights,
            stairs.landings,
            cfg=GraphConfig(),
        )
        seconds.append(time.perf_counter() - start)

    floor_rasters = [i for i, r in enumerate(graph.clearance_rasters) if r.kind == NODE_FLOOR]
    floor_cells = int(sum(np.isfinite(graph.clearance_rasters[i].surface_z_m).sum() for i in floor_rasters))
    floor_nodes = int((graph.node_kind == NODE_FLOOR).sum())
    result = {
        "points": int(scan.points.shape[0]),
        "full_leaves": len(octree.full),
        "empty_leaves": len(octree.empty),
        "storeys": len(enrichment.storeys.storeys),
        "flights": len(stairs.flights),
        "landings": len(stairs.landings),
        "build_s": round(min(seconds), 3),
        "build_s_all": [round(s, 3) for s in seconds],
        "nodes": graph.n_nodes,
        "edges": graph.n_edges,
        "floor_nodes": floor_nodes,
        "stair_nodes": int((graph.node_kind == NODE_STAIR).sum()),
        "uniform_grid_floor_nodes": floor_cells,
        "floor_node_ratio": round(floor_cells / max(floor_nodes, 1), 2),
        "enrichment_s": {k: round(v, 3) for k, v in ctx.timings_s.items()},
        "machine": platform.platform(),
    }
    result["meets_targets"] = bool(
        result["build_s"] <= TARGET_BUILD_S and result["floor_node_ratio"] >= TARGET_NODE_RATIO
    )
    width = max(len(k) for k in result)
    for key, value in result.items():
        print(f"{key:<{width}}  {value}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    return 0 if result["meets_targets"] else 1


if __name__ == "__main__":
    raise SystemExit(main())

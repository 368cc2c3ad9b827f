"""Route queries on a larger synthetic building: latency, length against the true-geometry reference, and the
octree-cut floor graph against a uniform leaf-size grid of the same walkable cells.

Runs ``octonav process`` once, then routes a few hundred random person pairs in process (p50/p95 latency,
target p95 <= 20 ms), compares a subset with the reference path-finder of ``tests/reference_grid.py``
(length ratio distribution, target <= 1.05) and repeats both on a uniform graph with one node per walkable
leaf cell. Writes ``bench/results/routing.json``.

Latency is reported as wall time and as the query thread's CPU time (steadier on a shared machine).
``--baseline REV`` times the same pairs on the same graph with the routing code of git revision ``REV``
(extracted with ``git archive`` into a temporary directory, run in a subprocess) for a same-run comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app import pipeline
from app.errors import NoRoute
from app.frame import LocalFrame
from app.graph.types import NODE_FLOOR, NavGraph, assemble_graph, load_npz
from app.profiles import load_profile
from app.routing import Router
from app.synth import BuildingSpec, generate, write_scan

sys.path.insert(0, str(Path(__file__).parent.parent / "tests"))
from reference_grid import ReferenceGrid, path_length_m  # noqa: E402

RESULTS = Path(__file__).parent / "results"


def uniform_graph(graph: NavGraph, max_step_m: float) -> NavGraph:
    """One node per walkable raster cell of every layer, face-adjacent edges within and between layers."""
    xyz, layer_of, index, clearance, headroom = [], [], [], [], []
    start = 0
    for k, raster in enumerate(graph.clearance_rasters):
        ok = np.isfinite(raster.surface_z_m)
        ix, iy = np.nonzero(ok)
        ids = np.full(raster.shape, -1, np.int64)
        ids[ix, iy] = start + np.arange(len(ix))
        start += len(ix)
        index.append(ids)
        centre = raster.origin_xy_m + (np.column_stack([ix, iy]) + 0.5) * raster.cell_m
        xyz.append(np.column_stack([centre, raster.surface_z_m[ix, iy]]))
        layer_of.append(np.full(len(ix), k, np.int16))
        clearance.append(raster.clearance_m[ix, iy])
        headroom.append(raster.headroom_m[ix, iy])
    node_xyz = np.concatenate(xyz)
    node_layer = np.concatenate(layer_of)
    kinds = np.array([r.kind for r in graph.clearance_rasters], np.int8)[node_layer]
    storeys = np.array([r.storey for r in graph.clearance_rasters], np.int16)[node_layer]
    cell = graph.leaf_size_m
    src, dst = [], []
    for a, ra in enumerate(graph.clearance_rasters):
        for b, rb in enumerate(graph.clearance_rasters):
            if b < a:
                continue
            shift = np.round((rb.origin_xy_m - ra.origin_xy_m) / cell).astype(int)
            for dx, dy in ((0, 0), (1, 0), (0, 1), (-1, 0), (0, -1)) if b > a else ((1, 0), (0, 1)):
                # cell (i, j) of a and cell (i + dx - shift, j + dy - shift) of b
                ia, ja = np.nonzero(index[a] >= 0)
                ib, jb = ia + dx - shift[0], ja + dy - shift[1]
                ok = (ib >= 0) & (jb >= 0) & (ib < rb.shape[0]) & (jb < rb.shape[1])
                u = index[a][ia[ok], ja[ok]]
                v = index[b][ib[ok], jb[ok]]
                keep = v >= 0
                src.append(u[keep])
                dst.append(v[keep])
    return assemble_graph(
        node_xyz=node_xyz,
        node_storey=storeys,
        node_kind=kinds,
        node_size_m=np.full(len(node_xyz), cell, np.float32),
        node_clearance_m=np.concatenate(clearance),
        node_headroom_m=np.concatenate(headroom),
        node_layer=node_layer,
        pair_a=np.concatenate(src),
        pair_b=np.concatenate(dst),
        max_step_m=max_step_m,
        clearance_rasters=graph.clearance_rasters,
        leaf_size_m=graph.leaf_size_m,
    )


def time_queries(router: Router, pairs_local: np.ndarray, profile_name: str) -> dict[str, float]:
    profile = load_profile(profile_name)
    start = time.perf_counter()
    router.profile_graph(profile)
    filter_s = time.perf_counter() - start
    prepare = getattr(router, "prepare", None)  # the portal tables (absent in older revisions)
    start = time.perf_counter()
    if prepare is not None:
        prepare((profile,))
    tables_s = time.perf_counter() - start
    tables = router.portal_tables(profile) if prepare is not None else None
    tables_mb = tables.nbytes / 1e6 if tables is not None else 0.0
    wall, cpu, failed = [], [], 0
    for a, b in pairs_local:
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            router.route(a, b, profile)
        except NoRoute:
            failed += 1
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    ms, cpu_ms = np.array(wall) * 1e3, np.array(cpu) * 1e3
    return {
        "pairs": len(ms),
        "no_route": failed,
        "p50_ms": round(float(np.percentile(ms, 50)), 2),
        "p95_ms": round(float(np.percentile(ms, 95)), 2),
        "max_ms": round(float(ms.max()), 2),
        "cpu_p50_ms": round(float(np.percentile(cpu_ms, 50)), 2),
        "cpu_p95_ms": round(float(np.percentile(cpu_ms, 95)), 2),
        "profile_filter_s": round(filter_s, 3),
        "portal_tables_s": round(tables_s, 3),
        "portal_tables_mb": round(tables_mb, 1),
    }


def time_baseline(revision: str, graph_path: Path, pairs_path: Path, work: Path) -> dict[str, float]:
    """:func:`time_queries` on the same graph and pairs with the ``app`` package of git ``revision``."""
    root = Path(__file__).resolve().parent.parent
    tree = work / "baseline"
    tree.mkdir()
    archive = subprocess.run(["git", "archive", revision, "app"], cwd=root, check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
    script = (
        "import json, sys, numpy as np; sys.path.insert(1, sys.argv[3]); from routing import time_queries;"
        " from app.graph.types import load_npz; from app.routing import Router;"
        " print(json.dumps(time_queries(Router(load_npz(sys.argv[1])), np.load(sys.argv[2]), 'person')))"
    )
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", script, str(graph_path), str(pairs_path), str(Path(__file__).parent)],
        env=env,
        cwd=tree,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def length_ratios(
    routers: dict[str, Router],
    grid: ReferenceGrid,
    sources: np.ndarray,
    targets: np.ndarray,
    frame: LocalFrame,
    model: object,
) -> dict[str, list[float]]:
    profile = grid.profile
    ratios: dict[str, list[float]] = {name: [] for name in routers}
    to_graph = lambda p: frame.to_local(model.to_world(p))  # noqa: E731
    for source in sources:
        references = grid.shortest(source, targets, profile.radius_m)
        for target, reference in zip(targets, references, strict=True):
            if reference is None:
                continue
            a, b = to_graph(np.stack([source, target]))
            for name, router in routers.items():
                try:
                    route = router.route(a, b, profile)
                except NoRoute:
                    ratios[name].append(float("inf"))
                    continue
                ratios[name].append(route.length_m / path_length_m(reference))
    return ratios


def summary(values: list[float]) -> dict[str, float]:
    v = np.array(values)
    finite = v[np.isfinite(v)]
    spread = (
        {f"p{q}": round(float(np.percentile(finite, q)), 4) for q in (0, 50, 90, 100)} if len(finite) else {}
    )
    return {
        "n": len(v),
        "no_route": int(np.sum(~np.isfinite(v))),
        **spread,
        "share_le_1.05": round(float(np.mean(v <= 1.05)), 3) if len(v) else None,
    }


#: routing targets: query p95 [ms], floor-node reduction against a uniform grid, length ratio to the reference
TARGET_P95_MS = 20.0
TARGET_NODE_REDUCTION = 5.0
TARGET_LENGTH_RATIO = 1.05


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pairs", type=int, default=300)
    parser.add_argument("--ratio-sources", type=int, default=6)
    parser.add_argument("--ratio-targets", type=int, default=8)
    parser.add_argument("--density", type=float, default=400.0)
    parser.add_argument("--baseline", metavar="REV", help="also time the routing code of git revision REV")
    args = parser.parse_args()
    spec = BuildingSpec(
        storeys=3,
        stair_directions=("+x", "-y"),
        footprint_m=(32.0, 14.0),
        furniture_density=0.6,
        density_per_m2=args.density,
        seed=21,
    )
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        scan = generate(spec)
        laz = write_scan(scan, Path(tmp) / "bench.laz")[0]
        result = pipeline.process(laz, Path(tmp) / "out")
        graph_path = Path(tmp) / "out" / "graph.npz"
        if not graph_path.is_file():
            raise SystemExit("octonav process wrote no graph.npz; wire the graph stage first")
        graph = load_npz(graph_path)
        model, frame = scan.model, result.frame
        grid = ReferenceGrid(model, load_profile("person"))
        r = load_profile("person").radius_m + 0.02
        points = np.concatenate([grid.free_points(rng, args.pairs, r, s) for s in range(spec.storeys)])
        pick = rng.choice(len(points), size=(args.pairs, 2))
        pairs_local = frame.to_local(model.to_world(points[pick.ravel()])).reshape(args.pairs, 2, 3)
        baseline = None
        if args.baseline:
            np.save(Path(tmp) / "pairs.npy", pairs_local)
            baseline = time_baseline(args.baseline, graph_path, Path(tmp) / "pairs.npy", Path(tmp))
    uniform = uniform_graph(graph, max_step_m=load_profile("person").max_step_m)
    routers = {"octree_cut": Router(graph), "uniform_grid": Router(uniform)}
    floor = graph.node_kind == NODE_FLOOR
    report = {
        "building": {"storeys": spec.storeys, "footprint_m": spec.footprint_m, "points": len(scan.points)},
        "nodes": {
            "octree_cut_floor": int(floor.sum()),
            "uniform_grid_floor": int(np.sum(uniform.node_kind == 0)),
            "octree_cut_total": graph.n_nodes,
            "uniform_grid_total": uniform.n_nodes,
        },
        "latency": {name: time_queries(router, pairs_local, "person") for name, router in routers.items()},
    }
    if baseline is not None:
        report["latency"][f"octree_cut_at_{args.baseline}"] = baseline
    report["nodes"]["floor_reduction"] = round(
        report["nodes"]["uniform_grid_floor"] / max(1, int(floor.sum())), 2
    )
    sources = grid.free_points(rng, args.ratio_sources, r, 0)
    targets = np.concatenate(
        [grid.free_points(rng, args.ratio_targets // 2, r, s) for s in (0, spec.storeys - 1)]
    )
    ratios = length_ratios(routers, grid, sources, targets, frame, model)
    report["length_ratio_vs_reference"] = {name: summary(v) for name, v in ratios.items()}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "routing.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    cut = report["latency"]["octree_cut"]
    checks = {
        f"route query p95 {cut['p95_ms']} ms <= {TARGET_P95_MS:g} ms": cut["p95_ms"] <= TARGET_P95_MS,
        f"floor nodes {report['nodes']['floor_reduction']}x fewer than the uniform grid >= "
        f"{TARGET_NODE_REDUCTION:g}x": report["nodes"]["floor_reduction"] >= TARGET_NODE_REDUCTION,
        f"length ratio max {report['length_ratio_vs_reference']['octree_cut']['p100']} <= "
        f"{TARGET_LENGTH_RATIO:g}": report["length_ratio_vs_reference"]["octree_cut"]["p100"]
        <= TARGET_LENGTH_RATIO,
    }
    for text, met in checks.items():
        print(f"{text}: {'met' if met else 'MISSED'}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())

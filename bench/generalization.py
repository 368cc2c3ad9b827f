"""Generalization bench: octonav on buildings it did not design.

Every case is scanned by the ray-casting scanner of :mod:`app.sim` (a walk through doors and up every
stair, occlusion, range-dependent density and noise), processed by ``octonav process`` and compared with
the truth the scan came from:

* **random plans** — a fixed list of seeds of :func:`app.sim.plans.random_scene` (every family, every
  stair type), each scanned at a density drawn log-uniformly from 80–3000 pts/m²;
* **IFC models** of real designs (``tests/data/ifc``), each at three densities;
* **real captures** (``tests/data/real``) against their hand annotations.

Per family, per stair type and per density band it reports per-point macro-F1 (min, p5, median) and each
class's F1, obstacle precision, storeys found/false (partial storeys apart), stair flights detected (≥ 50 %
of their points labelled stair), and, against reference routes planned on the true mesh by
:mod:`app.sim.walkgrid` (shares no code with octonav's graph), per profile: reachability right, the length
ratio (median, p95) and routes that collide with true walls or obstacles.

Writes ``bench/results/generalization.json`` (every case) and ``bench/results/generalization.md`` (the
tables; the README shows them). ``--smoke`` runs six small cases (the test suite does); ``--jobs`` sets the
worker processes (default: the machine's cores).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import traceback
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "bench" / "results"
IFC_DIR = ROOT / "tests" / "data" / "ifc"
REAL_DIR = ROOT / "tests" / "data" / "real"

#: the fixed seed list of the random plans; never edited to drop hard cases
SEEDS = tuple(range(200))
#: the density bands reported apart [pts/m² of seen surface]
DENSITY_BANDS = ((80.0, 150.0), (150.0, 400.0), (400.0, 1000.0), (1000.0, 3000.0))
DENSITY_RANGE = (80.0, 3000.0)
#: densities the IFC models are scanned at [pts/m²]
IFC_DENSITIES = (150.0, 500.0, 1500.0)
#: the point budget of one scan: a dense scan of a large plan is capped (its measured density is reported)
MAX_POINTS = 600_000
SMOKE_MAX_POINTS = 250_000
#: reference route pairs drawn per building (each routed for every profile)
PAIRS_PER_BUILDING = 4
PROFILES = ("person", "firefighter", "wheelchair")
#: a route collides when more than this share of its samples puts the body into true solid geometry
COLLISION_SHARE = 0.02
SCORED = ("floor", "ceiling", "wall", "stair", "obstacle")

#: targets of the navigation model on this bench (reported as met / missed)
TARGETS = {
    "macro_f1_median": 0.95,
    "macro_f1_p5": 0.90,
    "family_macro_f1_median": 0.93,
    "obstacle_precision_median": 0.85,
    "storeys_found": 0.99,
    "storeys_false": 0.01,
    "flights_detected": 0.98,
    "flights_detected_per_type": 0.95,
    "reachability_right": 0.98,
    "reachability_right_through_doors": 0.99,
    "length_ratio_p95": 1.05,
}


@dataclass(frozen=True)
class Case:
    """One building of the bench: ``kind`` is random, ifc or real."""

    kind: str
    name: str
    seed: int = 0
    density_per_m2: float = 0.0
    path: str = ""
    max_points: int = MAX_POINTS


def density_for(seed: int) -> float:
    """Scan density of random plan ``seed``: log-uniform over :data:`DENSITY_RANGE` (its own stream)."""
    rng = np.random.default_rng([seed, 8080])
    low, high = np.log(DENSITY_RANGE)
    return float(np.exp(rng.uniform(low, high)))


def all_cases(smoke: bool) -> list[Case]:
    if smoke:
        cap = SMOKE_MAX_POINTS
        randoms = [
            Case("random", f"random-{s}", s, d, max_points=cap)
            for s, d in ((0, 200.0), (1, 600.0), (2, 120.0), (3, 400.0))
        ]
        return [
            *randoms,
            Case("ifc", "IfcOpenHouse_IFC4@300", 0, 300.0, str(IFC_DIR / "IfcOpenHouse_IFC4.ifc"), cap),
            Case("real", "laser_room_pcl1", path=str(REAL_DIR / "laser_room_pcl1.laz")),
        ]
    cases = [Case("random", f"random-{s}", s, density_for(s)) for s in SEEDS]
    for model in sorted(IFC_DIR.glob("*.ifc")):
        cases += [Case("ifc", f"{model.stem}@{d:.0f}", i, d, str(model)) for i, d in enumerate(IFC_DENSITIES)]
    cases += [Case("real", p.stem, path=str(p)) for p in sorted(REAL_DIR.glob("*.laz"))]
    return cases


def density_band(density: float) -> str:
    for low, high in DENSITY_BANDS:
        if density < high:
            return f"{low:.0f}-{high:.0f}" if density >= low else f"<{low:.0f}"
    return f">={DENSITY_BANDS[-1][1]:.0f}"


# -- one case (runs in a worker process) -----------------------------------------------------------------


def _score_labels(out_dir: Path, truth: dict[str, np.ndarray], summary: dict[str, Any]) -> dict[str, Any]:
    import laspy

    from app.constants import STOREY_DIMENSION
    from app.evaluate import evaluate_arrays

    labelled = laspy.read(out_dir / "labelled.laz")
    found = np.array([s["floor_z"] for s in summary["storeys"] if not s["landing"]], np.float64)
    report = evaluate_arrays(
        np.asarray(labelled.classification), np.asarray(labelled[STOREY_DIMENSION]), found, truth
    ).to_dict()
    classes = report["classes"]
    with_support = [classes[c]["f1"] for c in SCORED if classes[c]["support"]]
    partial = np.asarray(truth.get("storey_partial", np.zeros(len(truth["storey_floor_z"]), bool)), bool)
    true_z = np.asarray(truth["storey_floor_z"], np.float64)
    matched = (
        (np.abs(true_z[:, None] - found[None, :]) <= 0.25).any(axis=1)
        if found.size
        else np.zeros(len(true_z), bool)
    )
    fractions = report["flights"]["stair_fraction"]
    flight_ids = np.unique(truth["flight"][truth["flight"] >= 0])
    types = [str(truth["flight_type"][f]) for f in flight_ids] if "flight_type" in truth else []
    return {
        "macro_f1": float(np.mean(with_support)) if with_support else 0.0,
        "classes": classes,
        "storeys": {
            "true": int(len(true_z)),
            "found": int(matched.sum()),
            "false": report["storeys"]["false"],
            "partial_true": int(partial.sum()),
            "partial_found": int((matched & partial).sum()),
            "found_total": int(len(found)),
        },
        "flights": [
            {"type": t, "stair_fraction": float(f), "detected": bool(f >= 0.5)}
            for t, f in zip(types, fractions, strict=False)
        ],
    }


def _score_routes(scene: Any, grid: Any, out_dir: Path, seed: int) -> list[dict[str, Any]]:
    from app.errors import OctonavError
    from app.outputs.route_geojson import route_from_dir
    from app.profiles import BUILTIN_PROFILES
    from app.sim.reference import reference_pairs

    pairs = reference_pairs(
        scene, grid, n_pairs=PAIRS_PER_BUILDING, rng=np.random.default_rng([seed, 7]), profiles=PROFILES
    )
    rows = []
    for pair in pairs:
        profile = BUILTIN_PROFILES[pair.profile]
        try:
            feature = route_from_dir(out_dir, pair.start_xyz.tolist(), pair.goal_xyz.tolist(), pair.profile)
            reachable = bool(feature["properties"].get("reachable", feature["geometry"] is not None))
            reason = feature["properties"].get("reason", "")
        except OctonavError as exc:
            feature, reachable, reason = None, False, str(exc)
        row = {
            "profile": pair.profile,
            "same_storey": bool(pair.same_storey),
            "through_door": bool(pair.through_door),
            "reference_reachable": bool(pair.reachable),
            "reference_length_m": float(pair.length_m),
            "reachable": reachable,
            "reason": reason[:160],
            "length_ratio": None,
            "collision": None,
        }
        if reachable and feature is not None and feature["geometry"] is not None:
            line = np.asarray(feature["geometry"]["coordinates"], np.float64)
            row["collision"] = bool(grid.collision_fraction(line, profile) > COLLISION_SHARE)
            if pair.reachable and pair.length_m > 0:
                row["length_ratio"] = float(feature["properties"]["length_m"]) / float(pair.length_m)
        rows.append(row)
    return rows


def simulator_version() -> str:
    """Hash of the simulator's sources: a cached scan is reused only while the scanner, the plans and the
    reference planner that made it are unchanged."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted((ROOT / "app" / "sim").rglob("*.py")):
        digest.update(path.relative_to(ROOT).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()[:16]


def _scan(case: Case, scene: Any, work: Path, cache: Path | None) -> tuple[Path, Any, dict[str, Any]]:
    """The scan of ``case`` (``.laz`` with its ``.traj.las`` and ``.truth.npz``), the reference walk grid
    and the scan's figures; from ``cache`` when it holds this case made by the same simulator, else made
    (and cached)."""
    import pickle
    import shutil

    from app.sim.simulate import simulate_scene
    from app.sim.walkgrid import WalkGrid

    key = f"{case.name}-d{case.density_per_m2:.3f}-n{case.max_points}-{simulator_version()}"
    if cache is not None and (cache / f"{key}.pkl").is_file():
        with (cache / f"{key}.pkl").open("rb") as stream:
            grid, figures = pickle.load(stream)
        return cache / f"{key}.laz", grid, {**figures, "cached": True}
    laz = work / f"{case.name}.laz"
    t0 = time.perf_counter()
    grid = WalkGrid.build(scene)  # one grid for the scanner's walk and the reference routes
    walk_grid_s = round(time.perf_counter() - t0, 2)
    sim = simulate_scene(
        scene, laz, density_per_m2=case.density_per_m2, max_points=case.max_points, seed=case.seed, grid=grid
    )
    figures = {
        "walk_grid_s": walk_grid_s,
        "simulate_s": round(sim.seconds, 2),
        "points": int(sim.n_points),
        "density_per_m2": float(sim.density_per_m2),
    }
    if cache is None:
        return laz, grid, figures
    cache.mkdir(parents=True, exist_ok=True)
    for suffix in (".laz", ".traj.las", ".truth.npz"):
        shutil.copyfile(laz.with_suffix(suffix), cache / f"{key}{suffix}.part")
        (cache / f"{key}{suffix}.part").replace(cache / f"{key}{suffix}")
    with (cache / f"{key}.pkl.part").open("wb") as stream:
        pickle.dump((grid, figures), stream)
    (cache / f"{key}.pkl.part").replace(cache / f"{key}.pkl")  # last: marks the entry complete
    return laz, grid, figures


def run_case(case: Case, work: Path, cache: Path | None = None) -> dict[str, Any]:
    """Scan (or read), process and score one case; errors become a row with ``error`` set. Scans are
    reused from ``cache`` when given (see :func:`_scan`)."""
    from app import pipeline

    started = time.perf_counter()
    row: dict[str, Any] = {**asdict(case), "family": case.kind, "stair_types": []}
    try:
        out_dir = work / case.name
        if case.kind == "real":
            import laspy

            from app.sim.annotations import score_capture

            result = pipeline.process(Path(case.path), out_dir)
            labelled = laspy.read(out_dir / "labelled.laz")
            annotations = json.loads((REAL_DIR / "annotations.json").read_text())
            xyz = np.c_[labelled.x, labelled.y, labelled.z]
            row["capture"] = score_capture(
                xyz, np.asarray(labelled.classification), result.summary, annotations[case.name]
            ).to_dict()
            row["points"] = int(len(xyz))
            row["process_s"] = round(float(sum(result.summary["timings_s"].values())), 2)
            return row
        if case.kind == "random":
            from app.sim.plans import random_scene

            scene = random_scene(case.seed)
        else:
            from app.sim.ifc import scene_from_ifc

            scene = scene_from_ifc(Path(case.path))
        row["family"] = scene.family or case.kind
        row["stair_types"] = sorted({f.stair_type for f in scene.flights})
        laz, grid, figures = _scan(case, scene, work, cache)
        row.update(figures)
        row["density_band"] = density_band(row["density_per_m2"])
        t0 = time.perf_counter()
        result = pipeline.process(laz, out_dir)
        row["process_s"] = round(time.perf_counter() - t0, 2)
        row["warnings"] = result.summary.get("warnings", [])
        with np.load(laz.with_suffix(".truth.npz")) as npz:
            truth = {k: npz[k] for k in npz.files}
        row.update(_score_labels(out_dir, truth, result.summary))
        t0 = time.perf_counter()
        row["routes"] = _score_routes(scene, grid, out_dir, case.seed)
        row["routes_s"] = round(time.perf_counter() - t0, 2)
    except Exception as exc:  # a crash is a result of the bench, reported, never hidden
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=6)
    finally:
        row["seconds"] = round(time.perf_counter() - started, 2)
    return row


def _run_in_worker(case: Case, cache: Path | None = None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="octonav-gen-") as tmp:
        return run_case(case, Path(tmp), cache)


# -- aggregation -----------------------------------------------------------------------------------------


def _stats(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "min": None, "p5": None, "median": None}
    a = np.asarray(values, np.float64)
    return {
        "n": int(len(a)),
        "min": float(a.min()),
        "p5": float(np.percentile(a, 5)),
        "median": float(np.median(a)),
    }


def _share(numerator: int, denominator: int) -> float | None:
    return numerator / denominator if denominator else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Group the scored rows by family, stair type and density band (real captures apart)."""
    scored = [r for r in rows if "macro_f1" in r]

    def group(members: list[dict[str, Any]]) -> dict[str, Any]:
        f1 = _stats([r["macro_f1"] for r in members])
        per_class = {
            c: _stats([r["classes"][c]["f1"] for r in members if r["classes"][c]["support"]])["median"]
            for c in SCORED
        }
        obstacle_precision = _stats(
            [r["classes"]["obstacle"]["precision"] for r in members if r["classes"]["obstacle"]["support"]]
        )["median"]
        st = [r["storeys"] for r in members]
        flights = [f for r in members for f in r["flights"]]
        routes = [x for r in members for x in r.get("routes", [])]
        per_profile = {}
        for profile in PROFILES:
            mine = [x for x in routes if x["profile"] == profile]
            doors = [x for x in mine if x["through_door"]]
            ratios = [x["length_ratio"] for x in mine if x["length_ratio"] is not None]
            per_profile[profile] = {
                "pairs": len(mine),
                "reachability_right": _share(
                    sum(x["reachable"] == x["reference_reachable"] for x in mine), len(mine)
                ),
                "reachability_right_through_doors": _share(
                    sum(x["reachable"] == x["reference_reachable"] for x in doors), len(doors)
                ),
                "reference_reachable": sum(x["reference_reachable"] for x in mine),
                "length_ratio_median": float(np.median(ratios)) if ratios else None,
                "length_ratio_p95": float(np.percentile(ratios, 95)) if ratios else None,
                "collisions": sum(bool(x["collision"]) for x in mine),
            }
        return {
            "buildings": len(members),
            "macro_f1": f1,
            "class_f1_median": per_class,
            "obstacle_precision_median": obstacle_precision,
            "storeys_found": _share(sum(s["found"] for s in st), sum(s["true"] for s in st)),
            "storeys_false": _share(sum(s["false"] for s in st), sum(s["found_total"] for s in st)),
            "partial_storeys_found": _share(
                sum(s["partial_found"] for s in st), sum(s["partial_true"] for s in st)
            ),
            "flights": len(flights),
            "flights_detected": _share(sum(f["detected"] for f in flights), len(flights)),
            "routes": per_profile,
        }

    random_rows = [r for r in scored if r["kind"] == "random"]
    by_family: dict[str, list] = defaultdict(list)
    by_band: dict[str, list] = defaultdict(list)
    for r in random_rows:
        by_family[r["family"]].append(r)
        by_band[r["density_band"]].append(r)
    by_type: dict[str, dict[str, Any]] = {}
    for stair_type in sorted({f["type"] for r in scored for f in r["flights"]}):
        flights = [f for r in scored for f in r["flights"] if f["type"] == stair_type]
        by_type[stair_type] = {
            "flights": len(flights),
            "detected": _share(sum(f["detected"] for f in flights), len(flights)),
            "buildings": sum(any(f["type"] == stair_type for f in r["flights"]) for r in scored),
        }
    return {
        "random": group(random_rows) if random_rows else None,
        "ifc": {r["name"]: group([r]) for r in scored if r["kind"] == "ifc"},
        "by_family": {k: group(v) for k, v in sorted(by_family.items())},
        "by_density_band": {k: group(v) for k, v in sorted(by_band.items(), key=lambda kv: _band_key(kv[0]))},
        "by_stair_type": by_type,
        "real": {r["name"]: r["capture"] for r in rows if "capture" in r},
        "errors": [{"name": r["name"], "error": r["error"]} for r in rows if "error" in r],
    }


def _band_key(band: str) -> float:
    digits = band.lstrip("<>=").split("-")[0]
    return float(digits) + (0.5 if band.startswith(">") else 0.0)


def check_targets(summary: dict[str, Any]) -> dict[str, bool | None]:
    """Which targets of :data:`TARGETS` the random plans meet (None: nothing to judge)."""
    g = summary["random"]
    if g is None:
        return {}

    def at_least(value: float | None, target: float) -> bool | None:
        return None if value is None else value >= target

    routes = g["routes"].values()
    ratios = [r["length_ratio_p95"] for r in routes if r["length_ratio_p95"] is not None]
    reach = [r["reachability_right"] for r in routes if r["reachability_right"] is not None]
    doors = [
        r["reachability_right_through_doors"]
        for r in routes
        if r["reachability_right_through_doors"] is not None
    ]
    types = [t["detected"] for t in summary["by_stair_type"].values() if t["detected"] is not None]
    families = [f["macro_f1"]["median"] for f in summary["by_family"].values() if f["macro_f1"]["n"]]
    return {
        "macro_f1_median": at_least(g["macro_f1"]["median"], TARGETS["macro_f1_median"]),
        "macro_f1_p5": at_least(g["macro_f1"]["p5"], TARGETS["macro_f1_p5"]),
        "family_macro_f1_median": at_least(min(families, default=None), TARGETS["family_macro_f1_median"])
        if families
        else None,
        "obstacle_precision_median": at_least(
            g["obstacle_precision_median"], TARGETS["obstacle_precision_median"]
        ),
        "storeys_found": at_least(g["storeys_found"], TARGETS["storeys_found"]),
        "storeys_false": None
        if g["storeys_false"] is None
        else g["storeys_false"] <= TARGETS["storeys_false"],
        "flights_detected": at_least(g["flights_detected"], TARGETS["flights_detected"]),
        "flights_detected_per_type": at_least(min(types), TARGETS["flights_detected_per_type"])
        if types
        else None,
        "reachability_right": at_least(min(reach), TARGETS["reachability_right"]) if reach else None,
        "reachability_right_through_doors": at_least(min(doors), TARGETS["reachability_right_through_doors"])
        if doors
        else None,
        "length_ratio_p95": (max(ratios) <= TARGETS["length_ratio_p95"]) if ratios else None,
    }


# -- tables ----------------------------------------------------------------------------------------------


def _f(value: float | None, digits: int = 2) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.0f} %"


def markdown(summary: dict[str, Any], meta: dict[str, Any]) -> str:
    """The bench's tables as Markdown (for the README)."""
    lines = [
        f"{meta['buildings']} buildings ({meta['random']} random plans of seeds {meta.get('seeds', '-')}, "
        f"{meta['ifc']} IFC scans, "
        f"{meta['real']} real captures), {meta['seconds'] / 60:.1f} min on {meta['jobs']} processes; "
        f"{len(summary['errors'])} cases failed to run.",
        "",
    ]
    head = (
        "| group | n | macro-F1 min / p5 / median | floor | ceiling | wall | stair | obstacle (prec.) | "
        "storeys found / false (partial found) | flights | person reach / ratio p95 | firefighter | "
        "wheelchair | collisions |"
    )
    lines += [head, "|" + "---|" * 14]

    def row(name: str, g: dict[str, Any]) -> str:
        f1, c, r = g["macro_f1"], g["class_f1_median"], g["routes"]

        def reach(p: str) -> str:
            return f"{_pct(r[p]['reachability_right'])} / {_f(r[p]['length_ratio_p95'], 3)}"

        return (
            f"| {name} | {g['buildings']} | {_f(f1['min'])} / {_f(f1['p5'])} / {_f(f1['median'])} | "
            f"{_f(c['floor'])} | {_f(c['ceiling'])} | {_f(c['wall'])} | {_f(c['stair'])} | "
            f"{_f(c['obstacle'])} ({_f(g['obstacle_precision_median'])}) | "
            f"{_pct(g['storeys_found'])} / {_pct(g['storeys_false'])} ({_pct(g['partial_storeys_found'])}) | "
            f"{_pct(g['flights_detected'])} of {g['flights']} | {reach('person')} | {reach('firefighter')} | "
            f"{reach('wheelchair')} | {sum(x['collisions'] for x in r.values())} |"
        )

    if summary["random"]:
        lines.append(row("**all random plans**", summary["random"]))
    lines += [row(f"family {k}", v) for k, v in summary["by_family"].items()]
    lines += [row(f"density {k} pts/m²", v) for k, v in summary["by_density_band"].items()]
    lines += [row(f"IFC {k}", v) for k, v in summary["ifc"].items()]
    lines += [
        "",
        "| stair type | flights | buildings | detected (≥ 50 % of points stair) |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {k} | {v['flights']} | {v['buildings']} | {_pct(v['detected'])} |"
        for k, v in summary["by_stair_type"].items()
    ]
    lines += [
        "",
        "| real capture | storeys found / expected | heights right | walls labelled wall | "
        "ceiling labelled ceiling | warnings |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in summary["real"].items():
        walls = ", ".join(f"{k} {_pct(v)}" for k, v in s["wall_fraction"].items()) or "–"
        lines.append(
            f"| {name} | {s['storeys_found']} / {s['storeys_expected']} | {s['heights_right']} | "
            f"{walls} | {_pct(s['ceiling_fraction'])} | {len(s['warnings'])} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--smoke", action="store_true", help="six small cases (what the test suite runs)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    parser.add_argument("--limit", type=int, help="run only the first N cases (development)")
    parser.add_argument(
        "--seeds",
        help="run only the random plans with seeds in START:STOP (the IFC models and real captures still "
        "run); the report names the range, so a partial run is never taken for the whole list",
    )
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder for the JSON and Markdown results")
    parser.add_argument(
        "--scan-cache",
        type=Path,
        help="keep the simulated scans here and reuse them while app/sim is unchanged (saves the scanner's "
        "and the reference grid's time on a re-run; the processing and scoring always run)",
    )
    args = parser.parse_args()

    from rich.console import Console

    from app.progress import step_progress

    cases = all_cases(args.smoke)[: args.limit]
    if args.seeds:
        start, stop = (int(v) for v in args.seeds.split(":"))
        cases = [c for c in cases if c.kind != "random" or start <= c.seed < stop]
    console = Console(width=220, stderr=True)
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with (
        step_progress("buildings", len(cases)) as advance,
        ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool,
    ):
        futures = {pool.submit(_run_in_worker, case, args.scan_cache): case for case in cases}
        for future in as_completed(futures):
            row = future.result()
            rows.append(row)
            status = row.get("error") or f"macro-F1 {_f(row.get('macro_f1'))}"
            line = f"{row['name']} ({row['family']}): {status} in {row['seconds']:.0f} s"
            if console.is_terminal:
                advance(line)
            else:
                console.print(line, highlight=False)
    rows.sort(key=lambda r: (r["kind"], r["seed"], r["name"]))
    summary = summarise(rows)
    targets = check_targets(summary)
    meta = {
        "seeds": args.seeds or f"{SEEDS[0]}:{SEEDS[-1] + 1}",
        "buildings": len(rows),
        "random": sum(r["kind"] == "random" for r in rows),
        "ifc": sum(r["kind"] == "ifc" for r in rows),
        "real": sum(r["kind"] == "real" for r in rows),
        "seconds": time.perf_counter() - started,
        "jobs": args.jobs,
        "smoke": args.smoke,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "generalization-smoke" if args.smoke else "generalization"
    (args.out / f"{stem}.json").write_text(
        json.dumps(
            {"meta": meta, "summary": summary, "targets": targets, "cases": rows}, indent=1, default=float
        )
    )
    table = markdown(summary, meta)
    (args.out / f"{stem}.md").write_text(table)
    print(table)
    for name, met in targets.items():
        print(f"target {name} {TARGETS[name]}: {'-' if met is None else ('met' if met else 'MISSED')}")
    if summary["errors"]:
        print(
            f"{len(summary['errors'])} cases failed to run: "
            + "; ".join(f"{e['name']}: {e['error']}" for e in summary["errors"][:5]),
            file=sys.stderr,
        )
        return 2
    return 0 if all(v is not False for v in targets.values()) or args.smoke else 1


if __name__ == "__main__":
    raise SystemExit(main())

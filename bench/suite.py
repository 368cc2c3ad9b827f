"""Synthetic suite: every building of ``app.synth.SUITE`` through ``octonav process`` and ``evaluate``.

Prints one row per building (storeys, per-class F1, stair flights, rotation, time) and writes
``bench/results/suite.json``. Run by ``make bench``; ``--only NAME`` runs one building.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from app import pipeline
from app.evaluate import evaluate_dir
from app.progress import step_progress
from app.synth import SUITE, generate, write_scan

RESULTS = Path(__file__).parent / "results"


def run_one(name: str, work: Path) -> dict:
    spec = SUITE[name]
    scan_path = work / f"{name}.laz"
    write_scan(generate(spec), scan_path)
    start = time.perf_counter()
    result = pipeline.process(scan_path, work / name)
    seconds = time.perf_counter() - start
    report = evaluate_dir(work / name, scan_path.with_suffix(".truth.npz"))
    rotation_error = abs(((result.summary["frame"]["rotation_deg"] - spec.rotation_deg) + 45) % 90 - 45)
    return {
        "name": name,
        "storeys": spec.storeys,
        "noise_m": spec.noise_m,
        "rotation_deg": spec.rotation_deg,
        "trajectory": spec.write_trajectory,
        "points": result.summary["input"]["point_count"],
        "process_s": round(seconds, 2),
        "rotation_error_deg": round(rotation_error, 2),
        **report.to_dict(),
    }


def print_table(rows: list[dict], console: Console) -> None:
    table = Table(title="synthetic suite (per-point F1; storeys found/true (+false); flights detected/true)")
    for column in (
        "building",
        "noise",
        "rot",
        "traj",
        "storeys",
        "floor",
        "ceiling",
        "wall",
        "stair",
        "obstacle",
        "flights",
        "rot err",
        "points",
        "s",
    ):
        table.add_column(column, justify="right")
    for r in rows:
        c = r["classes"]
        table.add_row(
            r["name"],
            f"{r['noise_m']:.2f}",
            f"{r['rotation_deg']:.0f}",
            "y" if r["trajectory"] else "n",
            f"{r['storeys']['found']}/{r['storeys']['true']} (+{r['storeys']['false']})",
            *(
                f"{c[k]['f1']:.3f}" if c[k]["support"] else "-"
                for k in ("floor", "ceiling", "wall", "stair", "obstacle")
            ),
            f"{r['flights']['detected']}/{r['flights']['true']}",
            f"{r['rotation_error_deg']:.2f}",
            f"{r['points']:,}",
            f"{r['process_s']:.1f}",
        )
    console.print(table)


#: targets at noise <= 1 cm (per-point F1)
TARGET_F1 = {"floor": 0.95, "ceiling": 0.95, "wall": 0.95, "stair": 0.85, "obstacle": 0.85}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--only", action="append", help="run only this building (repeatable)")
    args = parser.parse_args()
    names = args.only or list(SUITE)
    console = Console(width=200)
    rows = []
    # a progress bar on a terminal (it prints each finished building); plain lines in logs
    with tempfile.TemporaryDirectory() as tmp, step_progress("buildings", len(names)) as advance:
        for name in names:
            rows.append(run_one(name, Path(tmp)))
            line = f"{name}: done in {rows[-1]['process_s']} s"
            if console.is_terminal:
                advance(line)
            else:
                console.print(line)
    print_table(rows, console)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "suite.json").write_text(json.dumps(rows, indent=2))
    low_noise = [r for r in rows if r["noise_m"] <= 0.01 + 1e-9]
    met = True
    for name, target in TARGET_F1.items():
        scored = [r["classes"][name]["f1"] for r in low_noise if r["classes"][name]["support"]]
        worst = min(scored, default=1.0)
        met &= worst >= target
        console.print(
            f"worst {name} F1 at noise <= 1 cm: {worst:.3f} (target >= {target}: "
            f"{'met' if worst >= target else 'MISSED'})"
        )
    storeys_ok = all(
        r["storeys"]["found"] == r["storeys"]["true"] and not r["storeys"]["false"] for r in low_noise
    )
    flights_ok = all(r["flights"]["detected"] == r["flights"]["true"] for r in low_noise)
    console.print(f"all storeys found, none false: {storeys_ok}; every stair flight detected: {flights_ok}")
    return 0 if met and storeys_ok and flights_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""``octonav process`` on ever larger buildings: wall time against the read-and-sort floor, peak memory.

Each building is a synthetic one (:mod:`app.synth`) at a fixed scan density whose footprint grows with the
point count, so a larger cloud is a larger building, not a denser scan of the same one. Per size, in fresh
subprocesses on the same LAZ file: ``octonav process FILE --out DIR`` (the wall time from launch to exit,
start-up included) and the floor of :func:`bench.pipeline.read_and_sort_floor` (read and validate the
file, sort its leaf-size cell keys). The memory of each subprocess and its children (the LAZ decoder) is
polled from ``/proc`` every 20 ms; their sum at its highest is the peak. Not a timed test: it reports.
Writes ``bench/results/scale.json`` and ``.md``.

    python bench/scale.py                      # 5 M and 20 M points
    python bench/scale.py --points 60000000    # one size
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.synth import BuildingSpec, generate, visible_area_m2, write_scan  # noqa: E402

RESULTS = Path(__file__).parent / "results"
MIB = 1024 * 1024
POLL_S = 0.02
#: the largest footprint side the template generator builds [m]
MAX_SIDE_M = 200.0


def _load_floor() -> Any:
    """:func:`read_and_sort_floor` of ``bench/pipeline.py`` (bench/ is not a package)."""
    spec = importlib.util.spec_from_file_location("bench_pipeline", Path(__file__).parent / "pipeline.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.read_and_sort_floor


def scale_spec(target_points: int, density_per_m2: float, storeys: int) -> BuildingSpec:
    """A building of ``storeys`` whose footprint gives about ``target_points`` at ``density_per_m2``.

    The visible surface grows about with the footprint area (floors, ceilings, walls of rooms); two probe
    scans at 4 pts/m^2 correct the first guess.
    """
    directions = ("+x", "-y", "-x")[: storeys - 1]
    spec = BuildingSpec(storeys=storeys, stair_directions=directions, furniture_density=0.8, noise_m=0.01,
                        density_per_m2=density_per_m2)
    want_m2 = target_points / density_per_m2
    for _ in range(2):
        area = visible_area_m2(spec)
        grow = math.sqrt(want_m2 / area)
        x, y = spec.footprint_m
        side_x, side_y = min(x * grow, MAX_SIDE_M), min(y * grow, MAX_SIDE_M)
        spec = spec.replace(footprint_m=(round(max(side_x, 14.0), 1), round(max(side_y, 10.0), 1)))
    area = visible_area_m2(spec)
    return spec.replace(density_per_m2=target_points / area)


def _tree_rss_b(root: int) -> int:
    """Resident bytes of process ``root`` and all its descendants (0 for those that ended meanwhile)."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            status = Path(f"/proc/{entry}/status").read_text()
        except OSError:
            continue
        fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
        pid, ppid = int(entry), int(fields.get("PPid", "0").strip() or 0)
        children.setdefault(ppid, []).append(pid)
        rss[pid] = int(fields["VmRSS"].split()[0]) * 1024 if "VmRSS" in fields else 0
    total, stack = 0, [root]
    while stack:
        pid = stack.pop()
        total += rss.get(pid, 0)
        stack.extend(children.get(pid, []))
    return total


def run_measured(command: list[str], timeout_s: float) -> dict[str, Any]:
    """Run ``command``; its wall seconds, the peak resident memory of its process tree and its stdout."""
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peak = 0
    done = threading.Event()

    def poll() -> None:
        nonlocal peak
        while not done.is_set():
            peak = max(peak, _tree_rss_b(process.pid))
            done.wait(POLL_S)

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        stdout, stderr = process.communicate(timeout=timeout_s)
    finally:
        done.set()
        poller.join()
    wall_s = time.perf_counter() - start
    if process.returncode != 0:
        raise RuntimeError(f"{command[:4]} exited {process.returncode}: {stderr[-2000:]}")
    return {"wall_s": wall_s, "peak_rss_b": peak, "stdout": stdout}


def measure_size(target_points: int, density_per_m2: float, storeys: int, work: Path, timeout_s: float,
                 db: str | None) -> dict[str, Any]:
    spec = scale_spec(target_points, density_per_m2, storeys)
    scan_path = work / f"scale_{target_points}.laz"
    start = time.perf_counter()
    write_scan(generate(spec), scan_path)
    generate_s = time.perf_counter() - start
    floor = run_measured([sys.executable, __file__, "--floor", str(scan_path)], timeout_s)
    floor_s = json.loads(floor["stdout"])["floor_s"]
    out_dir = work / f"out_{target_points}"
    command = [sys.executable, "-m", "app.cli", "process", str(scan_path), "--out", str(out_dir)]
    process = run_measured(command + (["--db", db] if db else []), timeout_s)
    summary = json.loads((out_dir / "summary.json").read_text())
    points = summary["input"]["point_count"]
    memory = summary["memory"]
    result = {
        "points": points,
        "footprint_m": list(spec.footprint_m),
        "storeys": spec.storeys,
        "density_per_m2": round(spec.density_per_m2, 1),
        "file_mb": round(scan_path.stat().st_size / MIB, 1),
        "full_leaves": summary["octree"]["full_leaves"],
        "generate_s": round(generate_s, 2),
        "process_wall_s": round(process["wall_s"], 2),
        "stages_s": summary["timings_s"],
        "floor_s": round(floor_s, 2),
        "floor_wall_s": round(floor["wall_s"], 2),
        "ratio_to_floor": round(process["wall_s"] / floor_s, 2),
        "peak_rss_mb": round(process["peak_rss_b"] / MIB, 1),
        "floor_peak_rss_mb": round(floor["peak_rss_b"] / MIB, 1),
        "bytes_per_point": round(process["peak_rss_b"] / points, 1),
        "points_per_s": round(points / process["wall_s"]),
        "stage_peak_rss_mb": memory["peak_rss_mb"],
        "process_peak_rss_mb": memory["process_peak_rss_mb"],
        "decoder_peak_rss_mb": memory["decoder_peak_rss_mb"],
    }
    for path in work.glob(f"scale_{target_points}*"):
        path.unlink()
    return result


def markdown(results: list[dict[str, Any]], command: str) -> str:
    lines = [
        "# octonav process at scale",
        "",
        f"`{command}` on this machine ({os.cpu_count()} cores); one run per size.",
        "Wall time from launch to exit of `octonav process` (start-up included); floor = read + validate the",
        "LAZ + sort its leaf-size cell keys, in its own process; peak = the most resident memory of the",
        "process and its LAZ decoder child together (polled every 20 ms).",
        "",
        "| points | footprint m | process s | floor s | ratio | peak RSS MB | bytes/point | points/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['points']:,} | {r['footprint_m'][0]:g} x {r['footprint_m'][1]:g} x {r['storeys']} | "
            f"{r['process_wall_s']:.1f} | {r['floor_s']:.1f} | {r['ratio_to_floor']:.2f} | "
            f"{r['peak_rss_mb']:,.0f} | {r['bytes_per_point']:.0f} | {r['points_per_s']:,} |"
        )
    stages = list(results[0]["stages_s"]) if results else []
    lines += ["", "Per stage: seconds / peak resident MB of the octonav process (summary.json):", "",
              "| points | " + " | ".join(stages) + " |", "|---|" + "---|" * len(stages)]
    for r in results:
        cells = [f"{r['stages_s'][s]:.1f} / {r['stage_peak_rss_mb'].get(s, 0):,.0f}" for s in stages]
        lines.append(f"| {r['points']:,} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--points", type=int, nargs="+", default=[5_000_000, 20_000_000],
                        help="point counts of the buildings (default: 5 M and 20 M)")
    parser.add_argument("--density", type=float, default=400.0, help="scan density [points/m^2]")
    parser.add_argument("--storeys", type=int, default=3, help="storeys of each building (1-4)")
    parser.add_argument("--db", default=None, help="also save each building (a URL or 'auto')")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds allowed per subprocess")
    parser.add_argument("--floor", type=Path, help=argparse.SUPPRESS)  # child mode: print the floor only
    args = parser.parse_args()
    if args.floor is not None:
        from app.config import PipelineConfig

        print(json.dumps({"floor_s": _load_floor()(args.floor, PipelineConfig())}))
        return 0
    results = []
    with tempfile.TemporaryDirectory(prefix="octonav-scale-") as tmp:
        for points in args.points:
            result = measure_size(points, args.density, args.storeys, Path(tmp), args.timeout, args.db)
            results.append(result)
            print(f"{result['points']:,} points: process {result['process_wall_s']:.1f} s, floor "
                  f"{result['floor_s']:.1f} s (ratio {result['ratio_to_floor']:.2f}), peak "
                  f"{result['peak_rss_mb']:,.0f} MB ({result['bytes_per_point']:.0f} B/point), "
                  f"{result['points_per_s']:,} points/s", flush=True)
    command = "python bench/scale.py " + " ".join(sys.argv[1:])
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scale.json").write_text(json.dumps({"command": command, "results": results}, indent=2))
    (RESULTS / "scale.md").write_text(markdown(results, command.strip()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

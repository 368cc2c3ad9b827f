"""The REST API under load on loopback: upload -> routable for a large synthetic building against
``octonav process`` of the same file (target <= 1.5 x), then the route endpoint from one client (service time)
and from concurrent clients (throughput, p50/p95 latency; target p95 <= 50 ms).

Upload -> routable is the upload until its job has finished, plus the first (cold) route of the building;
``octonav process FILE --out DIR`` (no database) runs before the server and the worker start.

Starts ``octonav serve`` and ``octonav worker`` as subprocesses against ``$DATABASE_URL`` (or the embedded
cluster) with a temporary data directory and a fresh organisation, and writes ``bench/results/api.json``.

The judged run is closed-loop: ``--clients`` keep-alive connections, each sending its next request as soon
as the answer arrives, for ``--seconds``. Its load comes from ``wrk`` (Debian package ``wrk``; ``make bench``
installs it) with ``bench/wrk_route.lua``: the load generator shares the machine's cores with the server, and
wrk costs ~0.1 ms of CPU per request where a Python client costs 2-4 ms (it is reported too, as
``route_python_client``, not judged). One client (service time) and clients with think time use Python.

    python bench/api.py                      # 2 M points, 20 clients for 20 s
    python bench/api.py --points 300000 --seconds 5   # a quick run
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.db.key_repository import create_api_key  # noqa: E402
from app.db.migrate import upgrade_head  # noqa: E402
from app.db.settings import database_url  # noqa: E402
from app.synth import generate, large_spec, write_scan  # noqa: E402

RESULTS = Path(__file__).parent / "results"
WRK_SCRIPT = Path(__file__).parent / "wrk_route.lua"
TARGET_P95_MS = 50.0
#: target: upload -> routable within this factor of ``octonav process`` of the same file
TARGET_ROUTABLE_RATIO = 1.5


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_ready(base_url: str, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{base_url}/readyz", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    raise RuntimeError("the API did not become ready")


def upload_and_process(http: httpx.Client, scan_path: Path) -> tuple[dict[str, Any], float, float]:
    """POST the scan and poll its job; returns (job, seconds until 202, seconds until the job finished)."""
    start = time.perf_counter()
    with scan_path.open("rb") as stream:
        accepted = http.post("/v1/buildings", files={"file": (scan_path.name, stream)}, timeout=600)
    accepted.raise_for_status()
    upload_s = time.perf_counter() - start
    while (job := http.get(accepted.json()["status_url"]).json())["state"] not in ("succeeded", "failed"):
        time.sleep(0.25)
    if job["state"] != "succeeded":
        raise RuntimeError(f"job failed: {job['error_code']}: {job['error_message']}")
    return job, upload_s, time.perf_counter() - start


def route_pairs(http: httpx.Client, building_id: str, count: int, seed: int) -> list[tuple[str, str]]:
    """Random start/goal pairs of floor graph nodes (input coordinates), anywhere in the building."""
    features = http.get(f"/v1/buildings/{building_id}/graph", timeout=600).json()["features"]
    xyz = np.array(
        [
            f["geometry"]["coordinates"]
            for f in features
            if f["properties"]["element"] == "node"
            and f["properties"]["kind"] == "floor"
            and f["properties"]["clearance_m"] >= 0.3
        ]
    )
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(xyz), size=(count, 2))
    return [(",".join(f"{v:.4f}" for v in xyz[a]), ",".join(f"{v:.4f}" for v in xyz[b])) for a, b in picks]


def load(
    base_url: str,
    key: str,
    building_id: str,
    pairs: list[tuple[str, str]],
    clients: int,
    think_s: float = 0.0,
) -> dict[str, Any]:
    """Send every pair once from ``clients`` threads (one keep-alive connection each).

    ``think_s = 0`` is a closed loop (each client sends its next request as soon as the answer arrives: the
    server's saturation); ``think_s > 0`` lets each client pause between its requests, like a person reading
    the route before asking again: a random start within ``think_s`` and exponentially distributed pauses of
    mean ``think_s``, so the clients do not fire in lock-step waves.
    """
    latencies_ms: list[float] = []
    statuses: dict[int, int] = {}
    lock, cursor = threading.Lock(), iter(range(len(pairs)))

    def client_loop(seed: int) -> None:
        pauses = np.random.default_rng(seed)
        if think_s:
            time.sleep(pauses.uniform(0, think_s))
        with httpx.Client(base_url=base_url, headers={"X-API-Key": key}, timeout=60) as http:
            while True:
                with lock:
                    index = next(cursor, None)
                if index is None:
                    return
                start, goal = pairs[index]
                began = time.perf_counter()
                response = http.get(f"/v1/buildings/{building_id}/route", params={"from": start, "to": goal})
                elapsed_ms = 1000 * (time.perf_counter() - began)
                with lock:
                    latencies_ms.append(elapsed_ms)
                    statuses[response.status_code] = statuses.get(response.status_code, 0) + 1
                if think_s:
                    time.sleep(pauses.exponential(think_s))

    threads = [threading.Thread(target=client_loop, args=(seed,)) for seed in range(clients)]
    began = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    wall_s = time.perf_counter() - began
    lat = np.array(latencies_ms)
    return {
        "clients": clients,
        "think_s": think_s,
        "requests": len(lat),
        "throughput_rps": round(len(lat) / wall_s, 1),
        "p50_ms": round(float(np.percentile(lat, 50)), 1),
        "p95_ms": round(float(np.percentile(lat, 95)), 1),
        "max_ms": round(float(lat.max()), 1),
        "statuses": {str(k): v for k, v in sorted(statuses.items())},
    }


def wrk_load(
    base_url: str,
    key: str,
    building_id: str,
    pairs: list[tuple[str, str]],
    clients: int,
    seconds: float,
    work: Path,
) -> dict[str, Any]:
    """``clients`` closed-loop connections from ``wrk`` (two threads) cycling through ``pairs``."""
    paths = Path(work) / "route_paths.txt"
    paths.write_text(
        "".join(f"/v1/buildings/{building_id}/route?from={start}&to={goal}\n" for start, goal in pairs)
    )
    done = subprocess.run(
        [
            "wrk",
            f"--threads={min(2, clients)}",
            f"--connections={clients}",
            f"--duration={seconds:g}s",
            "--timeout=10s",
            f"--script={WRK_SCRIPT}",
            base_url,
        ],
        env={**os.environ, "OCTONAV_PATHS": str(paths), "OCTONAV_KEY": key},
        capture_output=True,
        text=True,
        check=True,
    )
    stats = json.loads(done.stdout.strip().splitlines()[-1])
    return {
        "clients": clients,
        "load_generator": "wrk",
        "requests": stats["requests"],
        "throughput_rps": round(stats["requests"] / stats["duration_s"], 1),
        **{k: round(stats[k], 1) for k in ("p50_ms", "p95_ms", "p99_ms", "max_ms")},
        "non_2xx": stats["non_2xx"],
        "socket_errors": stats["socket_errors"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=2_000_000)
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=20.0, help="length of the judged closed-loop run")
    parser.add_argument("--pairs", type=int, default=2000, help="distinct random route queries")
    parser.add_argument(
        "--server-workers", type=int, default=2, help="uvicorn processes (one per core: routes are CPU)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--think-s", type=float, default=1.0, help="pause of each client between requests in the second run"
    )
    args = parser.parse_args()
    if shutil.which("wrk") is None:
        raise SystemExit("bench/api.py needs wrk: apt-get install wrk (make bench installs it)")

    url = database_url()
    upgrade_head(url)
    key = create_api_key(url, f"bench-{uuid.uuid4().hex[:8]}", label="bench/api.py")
    port = free_port()
    base_url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="octonav-api-bench-") as work:
        env = {**os.environ, "OCTONAV_DATA_DIR": str(Path(work) / "data"), "DATABASE_URL": url}
        scan_path = Path(work) / "bench.laz"
        spec = large_spec(args.points, seed=args.seed)
        write_scan(generate(spec), scan_path)
        cli = [sys.executable, "-m", "app.cli"]
        began = time.perf_counter()
        subprocess.run(
            [*cli, "process", str(scan_path), "--out", str(Path(work) / "process")],
            env=env,
            stdout=subprocess.DEVNULL,
            check=True,
        )
        process_s = time.perf_counter() - began
        server = subprocess.Popen(
            [
                *cli,
                "serve",
                "--port",
                str(port),
                "--db",
                url,
                "--workers",
                str(args.server_workers),
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        worker = subprocess.Popen(
            [*cli, "worker", "--db", url], env=env, stderr=subprocess.DEVNULL
        )
        try:
            wait_ready(base_url)
            with httpx.Client(base_url=base_url, headers={"X-API-Key": key}, timeout=60) as http:
                job, upload_s, finished_s = upload_and_process(http, scan_path)
                building_id = job["building_id"]
                pairs = route_pairs(http, building_id, args.pairs, args.seed)
                start, goal = pairs[0]
                began = time.perf_counter()
                first = http.get(f"/v1/buildings/{building_id}/route", params={"from": start, "to": goal})
                first.raise_for_status()
                routable_s = finished_s + time.perf_counter() - began
            # warm every server process (each loads the router and its portal tables once)
            wrk_load(base_url, key, building_id, pairs, args.clients, 5, Path(work))
            single = load(base_url, key, building_id, pairs[:200], 1)
            routes = wrk_load(base_url, key, building_id, pairs, args.clients, args.seconds, Path(work))
            python_client = load(base_url, key, building_id, pairs[:600], args.clients)
            paced = load(base_url, key, building_id, pairs[:200], args.clients, args.think_s)
            file_mb = round(scan_path.stat().st_size / 1e6, 1)
        finally:
            for process in (worker, server):
                process.terminate()
                process.wait(timeout=60)
    report = {
        "points": args.points,
        "file_mb": file_mb,
        "upload_to_202_s": round(upload_s, 2),
        "upload_to_finished_job_s": round(finished_s, 1),
        "upload_to_routable_s": round(routable_s, 1),
        "process_s": round(process_s, 1),
        "routable_over_process": round(routable_s / process_s, 2),
        "target_routable_ratio": TARGET_ROUTABLE_RATIO,
        "server_workers": args.server_workers,
        "route_one_client": single,
        "route": routes,
        "route_python_client": python_client,
        "route_with_think_time": paced,
        "target_p95_ms": TARGET_P95_MS,
        "p95_within_target": routes["p95_ms"] <= TARGET_P95_MS and routes["non_2xx"] == 0,
        "cpu_count": os.cpu_count(),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "api.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    routable = report["routable_over_process"] <= TARGET_ROUTABLE_RATIO
    print(
        f"upload -> routable {routable_s:.1f} s = {report['routable_over_process']} x octonav process "
        f"{process_s:.1f} s <= {TARGET_ROUTABLE_RATIO:g} x: {'met' if routable else 'MISSED'}"
    )
    met = report["p95_within_target"]
    print(
        f"route endpoint p95 {routes['p95_ms']} ms at {routes['throughput_rps']} requests/s under "
        f"{args.clients} clients (closed loop, wrk; {routes['non_2xx']} not 2xx) <= {TARGET_P95_MS:g} ms: "
        f"{'met' if met else 'MISSED'}"
    )
    print(
        f"(the same from {args.clients} Python threads: p95 {python_client['p95_ms']} ms at "
        f"{python_client['throughput_rps']} requests/s; reported, not judged)"
    )
    print(
        f"(with {args.think_s:g} s think time: p95 {paced['p95_ms']} ms at "
        f"{paced['throughput_rps']} requests/s; reported, not judged)"
    )
    return 0 if met and routable else 1


if __name__ == "__main__":
    sys.exit(main())

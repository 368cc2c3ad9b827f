"""Soak: mixed load on ``octonav serve`` and ``octonav worker`` while the worker is SIGKILLed and the embedded
database is restarted, for ``--seconds`` (default 10 minutes).

Judged: no job lost (every upload's job succeeds in the end), none duplicated (one building per distinct
upload, each job linked to its own), no server error other than 503, and 503 only while the database is
down (plus ``--grace`` seconds). Reported: requests by status, route p50/p95 outside faults and during them
(an outage window runs from stopping the database to the first ready answer), kills, restarts, jobs.

Runs against the embedded cluster only (it restarts it), with a temporary data directory and a fresh
organisation; writes ``bench/results/soak.json``.

    python bench/soak.py                      # 10 minutes
    python bench/soak.py --seconds 120        # a short run
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.db.embedded import ensure_cluster, stop_cluster  # noqa: E402
from app.db.key_repository import create_api_key  # noqa: E402
from app.db.migrate import upgrade_head  # noqa: E402
from app.synth import SUITE, generate, write_scan  # noqa: E402

RESULTS = Path(__file__).parent / "results"
#: LAS public header: offset to point data (uint32 at byte 96); intensity sits at byte 12 of a record
POINT_OFFSET_FIELD, INTENSITY_IN_RECORD = 96, 12
#: requests this long after an outage window make the "after faults" figure [s]
AFTER_S = 30.0
SPEC = SUITE["simple"].replace(rotation_deg=12.0, offset_m=(85000.0, 445000.0, 3.0))


@dataclass
class Log:
    """Everything the load threads and the fault loop record (appends are atomic under the GIL)."""

    requests: list[tuple[float, float, int, str]] = field(default_factory=list)  # start, ms, status, kind
    outages: list[list[float]] = field(default_factory=list)  # [stop, ready again]
    kills: list[float] = field(default_factory=list)
    jobs: list[str] = field(default_factory=list)


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_ready(base_url: str, timeout_s: float) -> float:
    began = time.monotonic()
    while time.monotonic() - began < timeout_s:
        try:
            if httpx.get(f"{base_url}/readyz", timeout=2).status_code == 200:
                return time.monotonic()
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"{base_url} not ready after {timeout_s} s")


def variant(content: bytes, index: int) -> bytes:
    """The same cloud with one point's intensity changed: another content hash, the same building."""
    data = bytearray(content)
    offset = struct.unpack_from("<I", data, POINT_OFFSET_FIELD)[0]
    struct.pack_into("<H", data, offset + INTENSITY_IN_RECORD, index % 65536)
    return bytes(data)


def start_worker(url: str, env: dict[str, str], log_path: Path) -> subprocess.Popen[bytes]:
    with log_path.open("ab") as log:
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "app.cli",
                "worker",
                "--db",
                url,
                "--stalled-after",
                "6",
                "--recover-every",
                "3",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )


def route_load(
    base_url: str, key: str, building: str, pairs: list[tuple[str, str]], log: Log, stop: threading.Event
) -> None:
    with httpx.Client(base_url=base_url, headers={"X-API-Key": key}, timeout=30) as http:
        rng = random.Random(threading.get_ident())
        while not stop.is_set():
            start, goal = rng.choice(pairs)
            kind = rng.choices(["route", "building", "jobs"], weights=[8, 1, 1])[0]
            began = time.monotonic()
            try:
                if kind == "route":
                    status = http.get(
                        f"/v1/buildings/{building}/route", params={"from": start, "to": goal}
                    ).status_code
                elif kind == "building":
                    status = http.get(f"/v1/buildings/{building}").status_code
                else:
                    status = http.get("/v1/buildings", params={"limit": 5}).status_code
            except httpx.TransportError:
                status = 0
            log.requests.append((began, 1000 * (time.monotonic() - began), status, kind))
            time.sleep(rng.uniform(0.0, 0.05))


def submit(http: httpx.Client, content: bytes, log: Log) -> None:
    for _ in range(30):  # an upload during an outage is 503: the client tries again, as a real one would
        began = time.monotonic()
        try:
            answer = http.post("/v1/buildings", files={"file": ("soak.las", content)})
            status = answer.status_code
        except httpx.TransportError:
            status = 0
        log.requests.append((began, 1000 * (time.monotonic() - began), status, "upload"))
        if status == 202:
            log.jobs.append(answer.json()["job_id"])
            return
        time.sleep(1.0)
    raise RuntimeError("an upload was refused for 30 s")


def percentile(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 1) if values else None


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=600)
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--job-every", type=float, default=20, help="seconds between uploads")
    parser.add_argument("--kill-every", type=float, default=45, help="seconds between worker SIGKILLs")
    parser.add_argument("--restart-every", type=float, default=60, help="seconds between database restarts")
    parser.add_argument("--outage", type=float, default=4, help="seconds the database stays down")
    parser.add_argument("--grace", type=float, default=3, help="503 allowed this long after an outage")
    parser.add_argument("--settle", type=float, default=400, help="seconds the last jobs may take")
    args = parser.parse_args()
    if os.environ.get("DATABASE_URL"):
        parser.error("the soak restarts the embedded cluster: unset DATABASE_URL")

    url = ensure_cluster()
    upgrade_head(url)
    work = Path(tempfile.mkdtemp(prefix="octonav-soak-"))
    env = {**os.environ, "OCTONAV_DATA_DIR": str(work / "data")}
    port = free_port()
    base_url = f"http://127.0.0.1:{port}"
    with (work / "serve.log").open("wb") as serve_log:
        serve = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--db", url],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=serve_log,
        )
    worker = start_worker(url, env, work / "worker.log")
    log = Log()
    stop = threading.Event()
    try:
        wait_ready(base_url, 120)
        key = create_api_key(url, f"soak-{uuid.uuid4().hex[:8]}", label="soak")
        http = httpx.Client(base_url=base_url, headers={"X-API-Key": key}, timeout=120)
        scan = work / "scan.las"
        write_scan(generate(SPEC), scan)
        content = scan.read_bytes()
        print(f"building {len(content) / 1e6:.1f} MB; processing the route building", file=sys.stderr)
        job = http.post("/v1/buildings", files={"file": ("route.las", content)}).json()
        while (state := http.get(job["status_url"]).json())["state"] not in ("succeeded", "failed"):
            time.sleep(0.5)
        assert state["state"] == "succeeded", state
        building = str(state["building_id"])
        features = http.get(f"/v1/buildings/{building}/graph").json()["features"]
        floor = [
            f["geometry"]["coordinates"]
            for f in features
            if f["properties"]["element"] == "node"
            and f["properties"]["kind"] == "floor"
            and f["properties"]["clearance_m"] >= 0.4
        ]
        rng = random.Random(7)
        text = [",".join(f"{v:.4f}" for v in xyz) for xyz in floor]
        pairs = [(rng.choice(text), rng.choice(text)) for _ in range(500)]

        threads = [
            threading.Thread(target=route_load, args=(base_url, key, building, pairs, log, stop), daemon=True)
            for _ in range(args.clients)
        ]
        for thread in threads:
            thread.start()
        began = time.monotonic()
        next_job, next_kill, next_restart = began, began + args.kill_every, began + args.restart_every
        uploads = 0
        print(f"soak for {args.seconds:.0f} s", file=sys.stderr)
        while (now := time.monotonic()) - began < args.seconds:
            if now >= next_job:
                uploads += 1
                threading.Thread(
                    target=submit, args=(http, variant(content, uploads), log), daemon=True
                ).start()
                next_job = now + args.job_every
            if now >= next_kill:
                worker.send_signal(signal.SIGKILL)
                worker.wait()
                log.kills.append(now)
                worker = start_worker(url, env, work / "worker.log")
                next_kill = now + args.kill_every
            if now >= next_restart:
                down = time.monotonic()
                stop_cluster()
                time.sleep(args.outage)
                ensure_cluster()
                log.outages.append([down, wait_ready(base_url, 60)])
                next_restart = time.monotonic() + args.restart_every
            time.sleep(0.2)
        stop.set()
        for thread in threads:
            thread.join(timeout=60)
        # every upload queued: wait for the jobs to finish
        deadline = time.monotonic() + args.settle
        while len(log.jobs) < uploads and time.monotonic() < deadline:
            time.sleep(1)
        states: dict[int, dict[str, Any]] = {}
        while time.monotonic() < deadline:
            states = {j: http.get(f"/v1/jobs/{j}").json() for j in log.jobs}
            if all(s["state"] in ("succeeded", "failed") for s in states.values()):
                break
            time.sleep(2)
        buildings = http.get("/v1/buildings", params={"limit": 1000}).json()["buildings"]
    finally:
        stop.set()
        for process in (serve, worker):
            process.terminate()
        for process in (serve, worker):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()

    def in_outage(start: float, ms: float) -> bool:
        """Whether a request overlapped an outage window (a request begun just before it counts)."""
        return any(start <= b + args.grace and start + ms / 1000 >= a for a, b in log.outages)

    def after_outage(start: float) -> bool:
        """Whether a request began in the ``AFTER_S`` following an outage window."""
        return any(b + args.grace < start <= b + args.grace + AFTER_S for _, b in log.outages)

    statuses: dict[str, int] = {}
    for _, _, status, _ in log.requests:
        statuses[str(status)] = statuses.get(str(status), 0) + 1
    unexpected_5xx = [r for r in log.requests if r[2] >= 500 and r[2] != 503]
    stray_503 = [r for r in log.requests if r[2] == 503 and not in_outage(r[0], r[1])]
    lost_connections = [r for r in log.requests if r[2] == 0 and not in_outage(r[0], r[1])]
    routes = [r for r in log.requests if r[3] == "route" and r[2] == 200]
    succeeded = [j for j, s in states.items() if s["state"] == "succeeded"]
    linked = [s["building_id"] for s in states.values() if s["state"] == "succeeded"]
    report = {
        "seconds": args.seconds,
        "clients": args.clients,
        "requests": len(log.requests),
        "statuses": statuses,
        "worker_kills": len(log.kills),
        "database_restarts": len(log.outages),
        "outage_s": [round(b - a, 2) for a, b in log.outages],
        "uploads": uploads,
        "jobs_queued": len(log.jobs),
        "jobs_succeeded": len(succeeded),
        "jobs_attempts": sorted(s["attempts"] for s in states.values()),
        "buildings": len(buildings),
        "route_p50_ms_outside_faults": percentile([r[1] for r in routes if not in_outage(r[0], r[1])], 50),
        "route_p95_ms_outside_faults": percentile([r[1] for r in routes if not in_outage(r[0], r[1])], 95),
        "route_p95_ms_during_faults": percentile([r[1] for r in routes if in_outage(r[0], r[1])], 95),
        "route_p95_ms_after_faults": percentile([r[1] for r in routes if after_outage(r[0])], 95),
        "server_errors_other_than_503": len(unexpected_5xx),
        "503_outside_outages": len(stray_503),
        "connection_errors_outside_outages": len(lost_connections),
    }
    checks = {
        "no job lost": len(log.jobs) == uploads and len(succeeded) == uploads,
        "no job duplicated": len(set(linked)) == len(linked) and len(buildings) == uploads + 1,
        "no 5xx but 503": not unexpected_5xx,
        "503 only during outages": not stray_503 and not lost_connections,
    }
    report["checks"] = checks
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    for name, ok in checks.items():
        print(f"{'met   ' if ok else 'MISSED'} {name}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())

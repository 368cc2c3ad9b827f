"""Shared pieces of the job and worker tests: queue tables emptied, a small synthetic scan, row counts."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import psycopg

from app.synth import BuildingSpec, generate, write_scan

PROCRASTINATE_TABLES = (
    "procrastinate_jobs, procrastinate_events, procrastinate_periodic_defers, procrastinate_workers"
)
#: two storeys, one flight, ~0.2 M points: a few seconds per run
SMALL_SPEC = BuildingSpec(storeys=2, density_per_m2=120.0, seed=3)
PROJECT_DIR = Path(__file__).resolve().parents[1]


def empty_queue(url: str) -> None:
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute(f"TRUNCATE {PROCRASTINATE_TABLES} RESTART IDENTITY CASCADE")


def write_small_scan(path: Path, *, seed: int = 3) -> Path:
    """A small two-storey scan at ``path`` (plus ``.traj.las`` and ``.truth.npz`` beside it)."""
    write_scan(generate(SMALL_SPEC.replace(seed=seed)), path)
    return path


def query(url: str, sql: str, params: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    with psycopg.connect(url, autocommit=True) as conn:
        return conn.execute(sql, params).fetchall()


def building_counts(url: str, building_id: int) -> dict[str, int]:
    """Rows of one building in every table the pipeline writes."""
    counts = {}
    for table in ("leaves", "storeys", "stairs", "graph_nodes", "graph_edges", "graph_layers"):
        counts[table] = query(
            url, f"SELECT count(*) FROM octonav.{table} WHERE building_id = %s", (building_id,)
        )[0][0]
    return counts


def wait_for(condition: Callable[[], Any], timeout_s: float, what: str, poll_s: float = 0.05) -> Any:
    """Poll ``condition`` until it returns something truthy; fail with ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if result := condition():
            return result
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def start_worker(url: str, data_dir: Path, log_path: Path, *extra: str) -> subprocess.Popen[bytes]:
    """``octonav worker`` in a subprocess (its own process group, output to ``log_path``)."""
    env = {**os.environ, "OCTONAV_DATA_DIR": str(data_dir), "PYTHONPATH": str(PROJECT_DIR)}
    log = log_path.open("ab")
    return subprocess.Popen(
        [sys.executable, "-m", "app.cli", "worker", "--db", url, *extra],
        cwd=PROJECT_DIR,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


@contextmanager
def running_worker(url: str, data_dir: Path, log_path: Path,
                   *extra: str) -> Iterator[subprocess.Popen[bytes]]:
    """:func:`start_worker` for the length of a ``with`` block, then terminated (killed after 30 s)."""
    process = start_worker(url, data_dir, log_path, *extra)
    try:
        yield process
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()

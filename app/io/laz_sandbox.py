"""Run LAZ decoding of untrusted files in a child process with an address-space and a wall-clock limit.

One corrupted byte in a LAZ chunk table makes lazrs reserve gigabytes; under a memory limit the allocation
failure aborts the process, which no ``try`` can catch. The child takes that fall: the parent only sees an
exit status and turns it into :class:`~app.errors.InvalidPointCloud`.

Child protocol: :func:`main` with ``MEMORY_LIMIT_BYTES COMMAND ARGS...``. ``decode`` streams raw float64
x, y, z triples on stdout, which the parent reads straight into its preallocated array while the child
decodes the next chunk (no temporary file); ``label`` prints one JSON object. On a Python error the child
writes one ``Type: message`` line on stderr and exits 1.
"""

from __future__ import annotations

import io
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, cast

import numpy as np

from app.config import IngestConfig
from app.errors import InvalidPointCloud

#: the directory that holds the ``app`` package, put on the child's import path
_PROJECT_ROOT = Path(__file__).resolve().parents[2]
_REASON_CHARS = 200
# not ``-m app.io.laz_sandbox``: importing the ``app.io`` package already imports this module, and runpy
# would then execute it a second time
_CHILD_MAIN = "import sys; from app.io.laz_sandbox import main; sys.exit(main(sys.argv[1:]))"


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(_PROJECT_ROOT), env.get("PYTHONPATH")]))
    # a Rust abort prints a full backtrace otherwise; one short reason line is all the parent reports
    env["RUST_BACKTRACE"] = "0"
    # BLAS thread pools reserve address space per thread and the child does no linear algebra
    env["OPENBLAS_NUM_THREADS"] = "1"
    return env


def _last_line(text: str) -> str:
    # Rust appends "note: run with RUST_BACKTRACE=1 ..." after the actual panic or abort message
    lines = [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("note:")]
    return lines[-1][:_REASON_CHARS] if lines else "no message"


def _start(command: str, args: list[str], cfg: IngestConfig, stderr) -> subprocess.Popen:
    argv = [sys.executable, "-c", _CHILD_MAIN, str(cfg.laz_memory_limit_bytes), command, *args]
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=stderr,
                            env=_child_env())


def _raise_for_status(path: Path, returncode: int, stderr: str, timed_out: bool, cfg: IngestConfig) -> None:
    if timed_out:
        raise InvalidPointCloud(f"{path}: LAZ point data could not be decoded within ingest.laz_time_limit_s "
                                f"= {cfg.laz_time_limit_s} s")
    if returncode < 0:
        name = signal.Signals(-returncode).name
        raise InvalidPointCloud(f"{path}: LAZ point data could not be decoded (decoder killed by {name}, "
                                f"memory limit {cfg.laz_memory_limit_bytes} bytes: {_last_line(stderr)})")
    if returncode != 0:
        raise InvalidPointCloud(f"{path}: LAZ point data could not be decoded ({_last_line(stderr)})")


def decode_xyz_sandboxed(path: Path, point_count: int, cfg: IngestConfig) -> np.ndarray:
    """Decode the coordinates of a LAZ file in the limited child.

    Returns
    -------
    ndarray of float64, shape (k, 3)
        The points the child decoded, k <= ``point_count`` (the caller compares k with the header).

    Raises
    ------
    InvalidPointCloud
        "... could not be decoded ..." when the child fails, crashes, is killed, runs out of time or
        sends more than ``point_count`` points.
    """
    xyz = np.empty((point_count, 3), dtype=np.float64)
    buffer = xyz.data.cast("B")
    received = 0
    # stderr goes to a file: a pipe nobody reads while stdout streams could fill up and stall the child
    with tempfile.TemporaryFile() as stderr:
        child = _start("decode", [str(path.resolve()), str(cfg.chunk_points)], cfg, stderr)
        expired = threading.Event()

        def expire() -> None:
            expired.set()
            child.kill()

        timer = threading.Timer(cfg.laz_time_limit_s, expire)
        timer.start()
        try:
            stream = cast(io.BufferedReader, child.stdout)
            with stream:
                while received < len(buffer) and (n := stream.readinto(buffer[received:])):
                    received += n
                overflow = received == len(buffer) and bool(stream.read(1))
            if overflow:
                child.kill()
            returncode = child.wait()
        finally:
            timer.cancel()
            child.kill()  # no-op once it has exited; ends it if this thread was interrupted
            child.wait()
        stderr.seek(0)
        message = stderr.read().decode("utf-8", errors="replace")
    _raise_for_status(path, returncode, message, expired.is_set(), cfg)
    if overflow or received % (3 * xyz.itemsize):
        raise InvalidPointCloud(f"{path}: LAZ point data could not be decoded (decoder output does not match "
                                f"the {point_count} points of the header)")
    return xyz[: received // (3 * xyz.itemsize)]


def run_sandboxed(path: Path, command: str, args: list[str], cfg: IngestConfig) -> dict[str, Any]:
    """Run ``command`` (see :func:`_run_command`) in the limited child and return its JSON result.

    Raises
    ------
    InvalidPointCloud
        "... could not be decoded ..." when the child fails, crashes, is killed or runs out of time.
    """
    child = _start(command, args, cfg, subprocess.PIPE)
    try:
        stdout, stderr = child.communicate(timeout=cfg.laz_time_limit_s)
        timed_out = False
    except subprocess.TimeoutExpired:
        child.kill()
        stdout, stderr = child.communicate()
        timed_out = True
    _raise_for_status(path, child.returncode, stderr.decode("utf-8", errors="replace"), timed_out, cfg)
    try:
        return json.loads(stdout.decode().strip().splitlines()[-1])
    except (ValueError, IndexError):
        raise InvalidPointCloud(f"{path}: LAZ point data could not be decoded (the decoder gave no "
                                "result)") from None


def _run_command(command: str, args: list[str]) -> dict[str, Any] | None:
    # imported here: the parent side of this module must not depend on the reader and writer modules
    if command == "decode":
        from app.io.las import decode_xyz_to_stream

        source, chunk_points = args
        decode_xyz_to_stream(Path(source), sys.stdout.buffer, int(chunk_points))
        return None
    if command == "label":
        from app.io.labelled import write_labelled_points

        source, destination, labels_path, chunk_points, compress = args
        with np.load(labels_path) as labels:
            written = write_labelled_points(Path(source), Path(destination), labels["classification"],
                                            labels["storey"], int(chunk_points), compress == "1")
        return {"points_written": written}
    raise ValueError(f"unknown sandbox command {command!r}")


def main(argv: list[str]) -> int:
    """Child entry point: apply the memory limit, run the command, report its result."""
    memory_limit_bytes, command, *args = argv
    limit = int(memory_limit_bytes)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        result = _run_command(command, args)
    except Exception as error:  # the child reports every failure as one line; the parent classifies it
        print(f"{type(error).__name__}: {error}".replace("\n", " "), file=sys.stderr)
        return 1
    if result is not None:
        print(json.dumps(result))
    return 0

"""Decode untrusted LAZ files in a child process with an address-space and a wall-clock limit.

One corrupted byte in a LAZ chunk table makes lazrs reserve gigabytes; under a memory limit the allocation
failure aborts the process, which no ``try`` can catch. The child takes that fall: the parent only sees an
exit status and turns it into :class:`~app.errors.InvalidPointCloud`.

The child decodes the file once and keeps its point records, so writing ``labelled.laz`` later only encodes.
Protocol (:func:`main` with ``MEMORY_LIMIT_BYTES SOURCE CHUNK_POINTS KEEP``), int64 counts little-endian:

* stdout: frames ``count, count x (x, y, z) float64``, which the parent reads straight into its array while
  the child decodes the next chunk, then the count ``END_OF_POINTS``;
* then, per request: stdin carries one JSON line ``{"destination": ..., "compress": ...}``, n classification
  bytes and n int16 storeys; the child writes the labelled file and answers the points written on stdout;
* EOF on stdin (the parent closed the reader, or died) ends the child.

On a Python error the child writes one ``Type: message`` line on stderr and exits 1.
"""

from __future__ import annotations

import io
import json
import os
import resource
import signal
import struct
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn, cast

import numpy as np

from app.config import IngestConfig
from app.errors import InvalidPointCloud

#: the directory that holds the ``app`` package, put on the child's import path
_PROJECT_ROOT = Path(__file__).resolve().parents[2]
_REASON_CHARS = 200
# not ``-m app.io.laz_sandbox``: importing the ``app.io`` package already imports this module, and runpy
# would then execute it a second time
_CHILD_MAIN = "import sys; from app.io.laz_sandbox import main; sys.exit(main(sys.argv[1:]))"
_COUNT = struct.Struct("<q")
END_OF_POINTS = -1
_XYZ_BYTES = 3 * 8
#: an idle child exits at once on EOF; this only bounds the wait for one that does not
_EXIT_WAIT_S = 10.0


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


def _read_exactly(stream: io.BufferedIOBase, view: memoryview) -> bool:
    """Fill ``view`` from ``stream``; False if the stream ends first."""
    filled = 0
    while filled < len(view) and (n := stream.readinto(view[filled:])):
        filled += n
    return filled == len(view)


def _read_count(stream: io.BufferedIOBase) -> int | None:
    raw = bytearray(_COUNT.size)
    return _COUNT.unpack(raw)[0] if _read_exactly(stream, memoryview(raw)) else None


class LazDecoder:
    """The limited child holding one decoded LAZ file; a context manager that ends the child on exit.

    Every phase (decoding, each write from its request to its answer) gets ``cfg.laz_time_limit_s`` of
    wall-clock time; the idle wait between phases is not limited, so a long pipeline between reading and
    writing is fine.
    """

    def __init__(self, path: Path, cfg: IngestConfig, *, keep_points: bool) -> None:
        self.path, self._cfg = path, cfg
        # stderr goes to a file: a pipe nobody reads while stdout streams could fill up and stall the child
        self._stderr = tempfile.TemporaryFile()
        argv = [sys.executable, "-c", _CHILD_MAIN, str(cfg.laz_memory_limit_bytes), str(path.resolve()),
                str(cfg.chunk_points), str(int(keep_points))]
        self._child = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       stderr=self._stderr, env=_child_env())
        self._stdout = cast(io.BufferedReader, self._child.stdout)
        self._expired = threading.Event()
        self._write_timer: threading.Timer | None = None
        self.point_count = 0

    @property
    def pid(self) -> int:
        """Process id of the child."""
        return self._child.pid

    def __enter__(self) -> LazDecoder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc_info: object) -> None:
        # after an error nothing the child holds is needed: do not wait for it to finish converting
        self.close(kill=exc_type is not None)

    def close(self, *, kill: bool = False) -> None:
        """End the child: EOF on its stdin, then a kill if it does not exit promptly (or at once)."""
        if kill:
            self._child.kill()
        if self._write_timer is not None:
            self._write_timer.cancel()
        try:
            if self._child.stdin is not None:
                self._child.stdin.close()
        except BrokenPipeError:  # the child is already gone
            pass
        try:
            self._child.wait(timeout=_EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            self._child.kill()
            self._child.wait()
        finally:
            self._stdout.close()
            self._stderr.close()

    def _start_timer(self) -> threading.Timer:
        """A started timer that kills the child once ``cfg.laz_time_limit_s`` has passed."""

        def expire() -> None:
            self._expired.set()
            self._child.kill()

        timer = threading.Timer(self._cfg.laz_time_limit_s, expire)
        timer.daemon = True
        timer.start()
        return timer

    @contextmanager
    def _time_limit(self) -> Iterator[None]:
        timer = self._start_timer()
        try:
            yield
        finally:
            timer.cancel()

    def _fail(self, action: str) -> NoReturn:
        """Raise for a child whose output ended early: it crashed, failed, was killed or timed out."""
        returncode = self._child.wait()
        self._stderr.seek(0)
        reason = _last_line(self._stderr.read().decode("utf-8", errors="replace"))
        if self._expired.is_set():
            raise InvalidPointCloud(f"{self.path}: LAZ point data could not be {action} within "
                                    f"ingest.laz_time_limit_s = {self._cfg.laz_time_limit_s} s")
        if returncode < 0:
            name = signal.Signals(-returncode).name
            limit = self._cfg.laz_memory_limit_bytes
            raise InvalidPointCloud(f"{self.path}: LAZ point data could not be {action} (decoder killed by "
                                    f"{name}, memory limit {limit} bytes: {reason})")
        raise InvalidPointCloud(f"{self.path}: LAZ point data could not be {action} ({reason})")

    def read_xyz(self, point_count: int) -> np.ndarray:
        """Receive the decoded coordinates; call once, first.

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
        with self._time_limit():
            while (count := _read_count(self._stdout)) != END_OF_POINTS:
                if count is None:
                    self._fail("decoded")
                end = received + count * _XYZ_BYTES
                if count <= 0 or end > len(buffer):
                    self._child.kill()
                    raise InvalidPointCloud(f"{self.path}: LAZ point data could not be decoded (decoder "
                                            f"output does not match the {point_count} points of the header)")
                if not _read_exactly(self._stdout, buffer[received:end]):
                    self._fail("decoded")
                received = end
        self.point_count = received // _XYZ_BYTES
        return xyz[: self.point_count]

    def write_labelled(self, destination: Path, classification: np.ndarray, storey: np.ndarray,
                       compress: bool) -> int:
        """Have the child write its kept points with these labels to ``destination``; return points written.

        Raises
        ------
        InvalidPointCloud
            "... could not be written ..." when the child fails, crashes, is killed or runs out of time.
        """
        self.start_write(destination, classification, storey, compress)
        return self.finish_write()

    def start_write(self, destination: Path, classification: np.ndarray, storey: np.ndarray,
                    compress: bool) -> None:
        """Send a write request; return while the child encodes (on its own cores), see :meth:`finish_write`.

        The time limit runs from here to the end of :meth:`finish_write`.
        """
        stdin = cast(io.BufferedWriter, self._child.stdin)
        request = json.dumps({"destination": str(destination), "compress": compress}) + "\n"
        self._write_timer = self._start_timer()
        try:
            stdin.write(request.encode())
            stdin.write(np.ascontiguousarray(classification, dtype=np.uint8).data)
            stdin.write(np.ascontiguousarray(storey, dtype="<i2").data)
            stdin.flush()
        except BrokenPipeError:
            pass  # the child died; its status tells why, in finish_write

    def finish_write(self) -> int:
        """Wait for the write sent by :meth:`start_write`; return the points written.

        Raises
        ------
        InvalidPointCloud
            "... could not be written ..." when the child fails, crashes, is killed or runs out of time.
        """
        try:
            written = _read_count(self._stdout)
            if written is None:
                self._fail("written")
        finally:
            if self._write_timer is not None:
                self._write_timer.cancel()
                self._write_timer = None
        return written

    def kill(self) -> None:
        """End the child at once (a write in progress is abandoned) and wait for it."""
        self._child.kill()
        self._child.wait()


def _receive(stream: io.BufferedIOBase, dtype: str, count: int) -> np.ndarray:
    array = np.empty(count, dtype=dtype)
    if not _read_exactly(stream, array.data.cast("B")):
        raise EOFError("labels cut short")
    return array


def _serve(source: Path, chunk_points: int, keep_points: bool) -> None:
    # imported here: the parent side of this module must not depend on the reader and writer modules
    from app.io.labelled import output_header, to_output_points, write_output_points
    from app.io.las import decode_records

    out, requests = sys.stdout.buffer, cast(io.BufferedReader, sys.stdin.buffer)

    def send(xyz: np.ndarray) -> None:
        out.write(_COUNT.pack(len(xyz)))
        out.write(xyz.data.cast("B"))

    source_header, records = decode_records(source, chunk_points, send, keep=keep_points)
    out.write(_COUNT.pack(END_OF_POINTS))
    out.flush()
    # converted while the parent runs its stages, so a write only sets labels and encodes; chunk by chunk,
    # each input chunk is freed as soon as its output chunk exists
    header = output_header(source_header)
    for index, chunk in enumerate(records):
        records[index] = to_output_points(chunk, header)
    point_count = sum(len(r) for r in records)
    while line := requests.readline():
        request = json.loads(line)
        if not keep_points:
            raise ValueError("this decoder did not keep the points")
        classification = _receive(requests, "u1", point_count)
        storey = _receive(requests, "<i2", point_count)
        written = write_output_points(source_header, header, records, Path(request["destination"]),
                                      classification, storey, bool(request["compress"]))
        out.write(_COUNT.pack(written))
        out.flush()


def main(argv: list[str]) -> int:
    """Child entry point: apply the memory limit, decode, then serve write requests until EOF."""
    memory_limit_bytes, source, chunk_points, keep_points = argv
    limit = int(memory_limit_bytes)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        _serve(Path(source), int(chunk_points), keep_points == "1")
    except Exception as error:  # the child reports every failure as one line; the parent classifies it
        print(f"{type(error).__name__}: {error}".replace("\n", " "), file=sys.stderr)
        return 1
    return 0

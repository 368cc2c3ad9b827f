"""A build context with a timer and a memory high-water mark per stage (Recast ``rcContext`` style).

Peak memory is the resident set's high-water mark (``VmHWM`` in ``/proc/<pid>/status``, Linux). Before each
stage the mark is reset (writing ``5`` to ``/proc/self/clear_refs``), so a stage's figure is the most this
process held while that stage ran, not the most held so far. Where the reset is refused (or there is no
``/proc``) the figure falls back to ``getrusage``'s ``ru_maxrss``, which only grows: then it is the peak
up to the end of the stage. ``BuildContext.peak_reset`` says which one was measured.
"""

from __future__ import annotations

import resource
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MIB = 1024 * 1024


def _status_kib(pid: int | str, key: str) -> int | None:
    """A ``kB`` field of ``/proc/<pid>/status`` in KiB, or None when it cannot be read."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return None


def peak_rss_bytes(pid: int | str = "self") -> int | None:
    """Resident-set high-water mark of process ``pid`` in bytes (since its start or the last reset).

    Falls back to ``ru_maxrss`` for this process when ``/proc`` is not readable; None for another process
    whose status cannot be read (it has ended).
    """
    kib = _status_kib(pid, "VmHWM")
    if kib is not None:
        return kib * 1024
    if pid != "self":
        return None
    max_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return max_rss if sys.platform == "darwin" else max_rss * 1024  # bytes on macOS, KiB on Linux


def rss_bytes(pid: int | str = "self") -> int | None:
    """Current resident set of process ``pid`` in bytes, or None when it cannot be read."""
    kib = _status_kib(pid, "VmRSS")
    return None if kib is None else kib * 1024


def reset_peak_rss() -> bool:
    """Reset this process's resident-set high-water mark to its current size; False where not permitted."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


@dataclass
class BuildContext:
    """Collects wall-clock seconds and peak resident memory per stage, and forwards stage starts.

    ``on_stage(name, fraction_done)`` is called when a stage starts; the CLI draws a progress bar from it and
    the worker writes it into the job row. ``peak_rss_b[name]`` is the most memory this process held while
    the stage ran (see the module docstring); a stage run twice keeps its larger figure, and a stage inside
    another counts towards both.
    """

    stage_order: tuple[str, ...] = ()
    on_stage: Callable[[str, float], None] | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    peak_rss_b: dict[str, int] = field(default_factory=dict)
    #: True while every reset of the high-water mark worked (per-stage peaks), False once one was refused
    peak_reset: bool = True
    _open: list[str] = field(default_factory=list, repr=False)

    def _note_peak(self) -> None:
        """Fold the current high-water mark into every open stage."""
        peak = peak_rss_bytes()
        if peak is None:
            return
        for name in self._open:
            self.peak_rss_b[name] = max(self.peak_rss_b.get(name, 0), peak)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if self.on_stage is not None:
            done = self.stage_order.index(name) / len(self.stage_order) if name in self.stage_order else 0.0
            self.on_stage(name, done)
        # the mark so far belongs to the stages this one runs inside; then it starts again from here
        self._note_peak()
        self.peak_reset = reset_peak_rss() and self.peak_reset
        self._open.append(name)
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings_s[name] = self.timings_s.get(name, 0.0) + time.perf_counter() - start
            self._note_peak()
            self._open.remove(name)

    @property
    def total_s(self) -> float:
        return sum(self.timings_s.values())

    def memory_summary(self, point_count: int, *, other_peak_b: int | None = None) -> dict[str, Any]:
        """``summary.json``'s ``memory``: peak MiB per stage, the overall peak and bytes per input point.

        ``other_peak_b`` is the peak of a helper process that held data of the same run at the same time
        (the LAZ decoder child); ``bytes_per_point`` adds it to this process's peak, an upper bound of what
        the two held together.
        """
        peak_b = max(self.peak_rss_b.values(), default=0)
        total_b = peak_b + (other_peak_b or 0)
        return {
            "peak_rss_mb": {name: round(value / MIB, 1) for name, value in self.peak_rss_b.items()},
            "process_peak_rss_mb": round(peak_b / MIB, 1),
            "decoder_peak_rss_mb": None if other_peak_b is None else round(other_peak_b / MIB, 1),
            "bytes_per_point": round(total_b / point_count, 1) if point_count else None,
            "per_stage_peaks": self.peak_reset,
        }

"""A build context with a timer per stage (Recast ``rcContext`` / ``rcScopedTimer`` style)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field


@dataclass
class BuildContext:
    """Collects wall-clock seconds per stage and forwards stage starts to an optional progress callback.

    ``on_stage(name, fraction_done)`` is called when a stage starts; the CLI draws a progress bar from it and
    the worker writes it into the job row.
    """

    stage_order: tuple[str, ...] = ()
    on_stage: Callable[[str, float], None] | None = None
    timings_s: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if self.on_stage is not None:
            done = self.stage_order.index(name) / len(self.stage_order) if name in self.stage_order else 0.0
            self.on_stage(name, done)
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings_s[name] = self.timings_s.get(name, 0.0) + time.perf_counter() - start

    @property
    def total_s(self) -> float:
        return sum(self.timings_s.values())

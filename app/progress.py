"""Progress on a terminal: a rich bar for the running stage and one line per finished stage.

Quiet when stderr is not a terminal (pipes, CI logs, the worker), so scripted output stays clean; the worker
reports job progress through the same ``BuildContext.on_stage`` callback instead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from app.timing import BuildContext


def _bar(console: Console) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description:<12}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )


class StageLines:
    """``on_stage`` callback printing ``✓ <stage> <seconds>`` for each stage once the next one starts."""

    def __init__(self, ctx: BuildContext, console: Console, progress: Progress | None = None) -> None:
        self.ctx, self.console, self.progress = ctx, console, progress
        self.task = progress.add_task("start", total=len(ctx.stage_order)) if progress is not None else None
        self.current: str | None = None

    def __call__(self, name: str, fraction: float) -> None:
        self.finish()
        self.current = name
        if self.progress is not None and self.task is not None:
            done = round(fraction * len(self.ctx.stage_order))
            self.progress.update(self.task, description=name, completed=done)

    def finish(self) -> None:
        """Print the line of the stage that ran last (its time is in ``ctx.timings_s`` once it ended)."""
        if self.current is not None and self.current in self.ctx.timings_s:
            self.console.print(f"[green]✓[/] {self.current:<12} {self.ctx.timings_s[self.current]:7.2f} s")
            self.current = None


@contextmanager
def stage_progress(stages: tuple[str, ...], console: Console | None = None) -> Iterator[BuildContext]:
    """A BuildContext whose stages drive a progress bar and stage lines on a terminal; silent otherwise.

    >>> with stage_progress(("read", "write"), Console(file=__import__("io").StringIO())) as ctx:
    ...     with ctx.stage("read"):
    ...         pass
    >>> sorted(ctx.timings_s)
    ['read']
    """
    console = console or Console(stderr=True)
    if not console.is_terminal:
        yield BuildContext(stage_order=stages)
        return
    with _bar(console) as progress:
        ctx = BuildContext(stage_order=stages)
        lines = StageLines(ctx, console, progress)
        ctx.on_stage = lines
        yield ctx
        lines.finish()


@contextmanager
def step_progress(
    description: str, total: int | None, console: Console | None = None
) -> Iterator[Callable[[str], None]]:
    """Yield ``advance(label)`` for a loop of ``total`` steps (synthetic buildings, benchmark runs).

    ``total=None`` when the count is not known in advance. Each call counts one finished step and prints
    ``✓ <label>``; nothing is shown off a terminal.
    """
    console = console or Console(stderr=True)
    if not console.is_terminal:
        yield lambda label: None
        return
    with _bar(console) as progress:
        task = progress.add_task(description, total=total)

        def advance(label: str) -> None:
            console.print(f"[green]✓[/] {label}")
            progress.advance(task)

        yield advance

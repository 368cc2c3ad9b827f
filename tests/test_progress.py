"""Progress bars and stage lines on a terminal, silence elsewhere."""

from __future__ import annotations

import io

from rich.console import Console

from app.progress import stage_progress, step_progress


def test_terminal_gets_one_line_per_finished_stage() -> None:
    buffer = io.StringIO()
    console = Console(file=buffer, force_terminal=True, width=100)
    with stage_progress(("read", "octree", "write"), console) as ctx:
        for name in ("read", "octree", "write"):
            with ctx.stage(name):
                pass
    text = buffer.getvalue()
    assert [line.split()[1] for line in text.splitlines() if "✓" in line] == ["read", "octree", "write"]
    assert set(ctx.timings_s) == {"read", "octree", "write"}


def test_nothing_is_printed_when_not_a_terminal() -> None:
    buffer = io.StringIO()
    console = Console(file=buffer, force_terminal=False)
    with stage_progress(("read",), console) as ctx:
        with ctx.stage("read"):
            pass
    with step_progress("runs", 2, console) as advance:
        advance("first")
        advance("second")
    assert buffer.getvalue() == ""
    assert "read" in ctx.timings_s


def test_steps_are_listed_on_a_terminal() -> None:
    buffer = io.StringIO()
    console = Console(file=buffer, force_terminal=True, color_system=None, width=80)
    with step_progress("buildings", None, console) as advance:
        advance("simple.laz")
    assert "✓ simple.laz" in buffer.getvalue()

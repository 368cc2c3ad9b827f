"""``octonav view`` and ``octonav plot``: look at a processed building instead of reading its JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from app.cli_support import require_extra, user_errors
from app.viewer import MAX_CELLS_PER_CLASS

ProcessedDir = Annotated[Path, typer.Argument(help="directory written by 'octonav process'")]


def view(
    out_dir: ProcessedDir,
    out: Annotated[Path, typer.Option("--out", help="HTML file to write")] = Path("view.html"),
    max_cells: Annotated[
        int, typer.Option(help="largest number of cells drawn per class")
    ] = MAX_CELLS_PER_CLASS,
) -> None:
    """Write one standalone HTML page: 3D labelled cells, storeys, graph and routes (no network needed)."""
    with user_errors():
        require_extra("viewer", ("plotly",), "the viewer's pages")
        from app.viewer.page import write_view

        path = write_view(out_dir, out, max_cells_per_class=max_cells)
    print(path)


def plot(
    out_dir: ProcessedDir,
    out: Annotated[Path | None, typer.Option("--out", help="folder for the PNGs (default DIR/plots)")] = None,
    profile: Annotated[str, typer.Option(help="actor profile of the route on the clearance maps")] = "person",
) -> None:
    """Write diagnostic PNGs: z histogram, wall histograms with Hough lines, stair responses, clearance."""
    with user_errors():
        require_extra("plot", ("matplotlib",), "diagnostic plots")
    from app.plots import write_plots
    from app.progress import step_progress

    with user_errors(), step_progress("plots", None) as advance:
        paths = write_plots(out_dir, out, profile=profile, on_plot=lambda p: advance(p.name))
    for path in paths:
        print(path)


def register(app: typer.Typer) -> None:
    """Add ``view`` and ``plot`` to the octonav command line."""
    app.command()(view)
    app.command()(plot)

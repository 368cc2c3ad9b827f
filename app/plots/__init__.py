"""Diagnostic plots of a processed building (``octonav plot DIR``): PNGs in ``DIR/plots``.

``z_histogram.png``, and per storey ``walls_storey_<n>.png``, ``stairs_storey_<n>.png`` (bands with stair
evidence) and ``clearance_storey_<n>.png`` (with an example route). The viewer page links them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from app.plots import figures
from app.plots.diagnostics import Diagnostics, example_route, recompute
from app.viewer.page import PLOTS_DIR

__all__ = ["Diagnostics", "recompute", "write_plots"]

#: resolution of the saved PNGs
DPI = 110


def write_plots(out_dir: Path, plots_dir: Path | None = None, *, profile: str = "person",
                route_ends_local: tuple[np.ndarray, np.ndarray] | None = None,
                on_plot: Callable[[Path], None] | None = None) -> list[Path]:
    """Recompute the evidence of ``out_dir`` and write every diagnostic PNG; returns their paths.

    Parameters
    ----------
    out_dir
        Directory written by ``octonav process``.
    plots_dir
        Where the PNGs go (default ``out_dir/plots``, which the viewer links).
    profile
        Actor profile of the example route on the clearance maps.
    route_ends_local
        Start and goal of that route in the local frame (default: across the building's storeys).
    on_plot
        Called with each path once written (progress).

    Raises
    ------
    NotFound
        An output of ``octonav process`` is missing.
    """
    out_dir = Path(out_dir)
    plots_dir = Path(plots_dir) if plots_dir is not None else out_dir / PLOTS_DIR
    plots_dir.mkdir(parents=True, exist_ok=True)
    d = recompute(out_dir)
    real = [s.number for s in d.enrichment.storeys.storeys if not s.landing]
    pending: list[tuple[str, Callable[[], Figure]]] = [
        ("z_histogram", functools.partial(figures.z_histogram, d))
    ]
    pending += [(f"walls_storey_{n}", functools.partial(figures.walls, d, n)) for n in real]
    pending += [(f"stairs_storey_{band}", functools.partial(figures.stairs, d, band))
                for band, grids in sorted(d.enrichment.stairs.responses.items()) if grids["height"].size]
    if d.graph is not None:
        route = example_route(out_dir, d.graph, profile, route_ends_local)
        pending += [(f"clearance_storey_{n}", functools.partial(figures.clearance, d.graph, n, route))
                    for n in real]
    written = []
    for name, draw in pending:
        path = plots_dir / f"{name}.png"
        draw().savefig(path, dpi=DPI)
        written.append(path)
        if on_plot is not None:
            on_plot(path)
    return written

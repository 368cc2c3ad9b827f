"""Diagnostic figures in the manner of the thesis (Figs. 4.3-4.13): what each stage saw and decided.

Every function takes :class:`~app.plots.diagnostics.Diagnostics` and returns one matplotlib Figure (Agg, no
display); :func:`app.plots.write_plots` saves them. Lengths are metres in the building's local frame.
Figures are made without pyplot: nothing is registered globally, so a server can draw them in any thread.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_VERTICAL
from app.graph.types import NODE_FLOOR, NavGraph
from app.plots.diagnostics import Diagnostics
from app.routing import Route

ROUTE_COLOUR = "#ff00ff"


def z_histogram(d: Diagnostics) -> Figure:
    """Full leaves per z row, the peaks found, the peak threshold and the storey floors (thesis Fig. 4.3)."""
    h = d.enrichment.storeys.histogram
    fig = Figure(figsize=(6, 7), layout="constrained")
    ax = fig.subplots()
    ax.barh(h.bin_z_m, h.counts, height=d.octree.frame.leaf_size_m, color="#7f7f7f")
    ax.axvline(h.threshold, color="#1f77b4", ls="--", label=f"threshold {h.threshold:.0f} leaves")
    ax.plot(h.counts[h.peak_bins], h.bin_z_m[h.peak_bins], "o", color="#d62728", label="peaks")
    for s in d.enrichment.storeys.storeys:
        style = ":" if s.landing else "-"
        ax.axhline(s.floor_z_m, color="#f2c80f", ls=style, lw=2)
        ax.annotate(f"{'landing' if s.landing else 'storey'} {s.number}", (ax.get_xlim()[1], s.floor_z_m),
                    ha="right", va="bottom", fontsize=8)
    ax.set(xlabel="full leaves per row", ylabel="z (m)", title="z histogram: horizontal levels")
    ax.legend(loc="lower right")
    return fig


def _cell_m(d: Diagnostics, index: np.ndarray | list[int], axis: int) -> np.ndarray:
    """Local-frame coordinate of the centre of deepest-level cell ``index`` along ``axis``."""
    return d.octree.frame.centre_along(index, axis)


def walls(d: Diagnostics, storey: int) -> Figure:
    """X and Y histograms of a storey's non-horizontal leaves with the wall candidates, and the 2D
    histogram of its vertical leaves with the verified Hough segments (thesis Figs. 4.6-4.8)."""
    e, ijk = d.enrichment, d.octree.full.ijk
    index = [s.number for s in e.storeys.storeys].index(storey)
    available = ~(e.storeys.is_floor | e.storeys.is_ceiling)
    mine = (e.leaf_storey == storey) & available
    fig = Figure(figsize=(12, 7), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(3, 1), height_ratios=(1, 3))
    plan, top, side = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 1])
    vertical = mine & (d.orientation == ORIENT_VERTICAL)
    if vertical.any():
        i, j = ijk[vertical, 0], ijk[vertical, 1]
        edges = [np.arange(i.min(), i.max() + 2), np.arange(j.min(), j.max() + 2)]
        image, _, _ = np.histogram2d(i, j, bins=edges)
        extent = (*_cell_m(d, edges[0][[0, -1]] - 0.5, 0), *_cell_m(d, edges[1][[0, -1]] - 0.5, 1))
        plan.imshow(image.T, origin="lower", extent=extent, cmap="Greys", aspect="equal")
    for (i0, j0), (i1, j1) in e.walls.lines[index]:
        plan.plot(_cell_m(d, [i0, i1], 0), _cell_m(d, [j0, j1], 1), color="#2ca02c", lw=2)
    plan.set(xlabel="x (m)", ylabel="y (m)")
    upright = mine & (d.orientation != ORIENT_HORIZONTAL)
    for axis, ax in ((0, top), (1, side)):
        coord = _cell_m(d, ijk[upright, axis], axis)
        bins = np.arange(coord.min(initial=0), coord.max(initial=0) + d.octree.frame.length_m(1.5),
                         d.octree.frame.leaf_size_m)
        counts, edges_m = np.histogram(coord, bins=bins)
        centres = (edges_m[:-1] + edges_m[1:]) / 2
        if axis == 0:
            ax.plot(centres, counts, color="#555")
        else:
            ax.plot(counts, centres, color="#555")
        for c in e.walls.candidates[index][e.walls.candidates[index]["axis"] == axis]:
            position = d.octree.frame.origin[axis] + c["position_m"]
            line = ax.axvline if axis == 0 else ax.axhline
            line(position, color="#2ca02c" if c["verified"] else "#d62728", ls="-" if c["main"] else "--",
                 lw=1)
    top.set(ylabel="leaves", title=f"storey {storey}: walls (green verified, red rejected, dashed: not main)")
    side.set(xlabel="leaves")
    top.sharex(plan)
    side.sharey(plan)
    return fig


def stairs(d: Diagnostics, band: int) -> Figure:
    """Walking surfaces that are no level (their height) and the accepted staircases with their boxes."""
    e = d.enrichment.stairs
    grids = e.responses[band]
    shape = grids["height"].shape
    x0, y0 = e.grid_origin_m
    frame = d.octree.frame
    extent = (x0, x0 + frame.length_m(shape[0]), y0, y0 + frame.length_m(shape[1]))
    fig = Figure(figsize=(12, 5), layout="constrained")
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    shown = axes[0].imshow(np.ma.masked_invalid(grids["height"]).T, origin="lower", extent=extent,
                           cmap="viridis", interpolation="nearest")
    axes[0].set_title("walking surfaces off the levels: height (m)")
    fig.colorbar(shown, ax=axes[0], shrink=0.8)
    regions = np.ma.masked_equal(grids["regions"], 0)
    axes[1].imshow(regions.T, origin="lower", extent=extent, cmap="tab20", interpolation="nearest")
    axes[1].set_title("staircases")
    for flight in e.flights:
        fx0, fy0, fx1, fy1 = flight.footprint_m
        axes[1].add_patch(Rectangle((fx0, fy0), fx1 - fx0, fy1 - fy0, fill=False, ec="#d62728", lw=2))
        axes[1].annotate(f"{flight.n_risers} x {flight.riser_m:.2f}", ((fx0 + fx1) / 2, (fy0 + fy1) / 2),
                         color="#d62728", ha="center")
    for ax in axes:
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    fig.suptitle("stair evidence")
    return fig


def clearance(graph: NavGraph, storey: int, route: Route | None) -> Figure:
    """Clearance of a storey's floor raster with the part of ``route`` that lies on it (walls at 0)."""
    fig = Figure(figsize=(9, 6), layout="constrained")
    ax = fig.subplots()
    for raster in (r for r in graph.clearance_rasters if r.storey == storey and r.kind == NODE_FLOOR):
        nx, ny = raster.shape
        x0, y0 = raster.origin_xy_m
        extent = (x0, x0 + nx * raster.cell_m, y0, y0 + ny * raster.cell_m)
        shown = ax.imshow(np.ma.masked_less_equal(raster.clearance_m, 0).T, origin="lower", extent=extent,
                          cmap="magma_r", vmin=0)
        fig.colorbar(shown, ax=ax, label="clearance (m)")
    if route is not None:
        on_storey = route.vertex_storey == storey
        xy = np.where(on_storey[:, None], route.xyz[:, :2], np.nan)  # NaN breaks the line between storeys
        ax.plot(xy[:, 0], xy[:, 1], color=ROUTE_COLOUR, lw=2.5, label=f"route {route.length_m:.1f} m")
        ax.legend(loc="upper right")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=f"storey {storey}: clearance and route", aspect="equal")
    return fig

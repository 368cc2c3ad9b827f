"""Landings: flat platforms that stair flights start or end on and that are not storey floors.

Grids are those of one storey band (axis 0 = x, axis 1 = y); ``ij`` and ``z_m`` are all of the band's leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.config import StairConfig
from app.enrich.stair_flight import FlightFit


@dataclass(frozen=True)
class LandingFit:
    """A landing in band-grid terms."""

    cells: tuple[int, int, int, int]
    z_m: float
    flights: tuple[int, ...]
    """Indices into the band's accepted flights."""
    leaves: np.ndarray


def find_landings(flights: list[FlightFit], shape: tuple[int, int], ij: np.ndarray, z_m: np.ndarray,
                  upward: np.ndarray, available: np.ndarray, *, leaf_size_m: float,
                  cfg: StairConfig) -> list[LandingFit]:
    """Platforms the flights start or end on that are not storey floors: connected cells at the end's level.

    A flight end on a flat platform in the data, or on a storey flagged as a landing, seeds a connected
    component of cells with an upward-facing leaf within a third of a riser of that level, outside every
    flight; components larger than ``cfg.max_landing_area_m2`` are floors or mezzanines, not landings. Ends
    on the same platform share one landing. Its surface is stair even where the storey stage took it for
    floor (a landing is part of the staircase); of the leaves below it only available ones are.

    Parameters
    ----------
    flights : list of FlightFit
    shape : (int, int)
        Band grid shape.
    ij : (n, 2) int array, z_m : (n,) float array
        Cells and heights of all leaves of the band.
    upward : (n,) bool array
        Horizontal leaves and column tops.
    available : (n,) bool array
        Leaves no earlier stage claimed.
    """
    taken = np.zeros(shape, dtype=bool)
    for f in flights:
        i0, i1, j0, j1 = f.cells
        taken[i0:i1, j0:j1] = True
    max_cells = cfg.max_landing_area_m2 / leaf_size_m**2
    found: list[tuple[np.ndarray, set[int], float]] = []
    for index, f in enumerate(flights):
        for end, strip in ((f.bottom, f.end_strips[0]), (f.top, f.end_strips[1])):
            if not end[2]:
                continue
            near = upward & (np.abs(z_m - end[0]) <= max(f.riser_m / 3, leaf_size_m))
            flat = np.zeros(shape, dtype=bool)
            flat[ij[near, 0], ij[near, 1]] = True
            labels, _ = ndimage.label(flat & ~taken, structure=np.ones((3, 3)))
            i0, i1, j0, j1 = (max(v, 0) for v in strip)
            seeds = labels[i0:i1, j0:j1]
            seeds = seeds[seeds > 0]
            if seeds.size == 0:
                continue
            cells = labels == np.bincount(seeds).argmax()
            if cells.sum() > max_cells:
                continue
            for other in found:
                if (other[0] & cells).any():
                    other[0][:] |= cells
                    other[1].add(index)
                    break
            else:
                found.append((cells, {index}, end[0]))
    landings = []
    margin = cfg.surface_margin_m
    for cells, members, z_end in found:
        grown = ndimage.binary_dilation(cells)
        riser = max(flights[m].riser_m for m in members)
        on_cells = cells[ij[:, 0], ij[:, 1]]
        level = upward & on_cells & (np.abs(z_m - z_end) <= riser / 2)
        z = float(np.median(z_m[level])) if level.any() else z_end
        depth = max(riser + margin, cfg.depth_below_nosing_m)  # the platform's edge faces and structure
        band = grown[ij[:, 0], ij[:, 1]] & (z_m >= z - depth) & (z_m <= z + margin)
        # the platform's own surface is stair even where the storey stage called it floor
        surface = on_cells & (np.abs(z_m - z) <= riser / 2)
        leaves = np.flatnonzero((band & available) | surface)
        ii, jj = np.nonzero(cells)
        box = (int(ii.min()), int(ii.max()) + 1, int(jj.min()), int(jj.max()) + 1)
        landings.append(LandingFit(box, z, tuple(sorted(members)), leaves))
    return landings

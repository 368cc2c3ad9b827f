"""Wall columns along the axis-aligned walls of :mod:`app.enrich.wall_axes`: a verified wall's band, its
lintels, doors and hidden tops, and small free-standing pillars."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.config import WallConfig
from app.frame import OctreeFrame

# a door's jamb lies up to two cells beyond the gap in the full-height cells (``full`` is widened by one)
JAMB_CELLS = 2


@dataclass(frozen=True)
class ColumnImages:
    """The (shape) bool images of one storey's columns that :func:`mark_wall` reads."""

    full: np.ndarray
    """Full height and touching the ceiling (:class:`app.enrich.wall_columns.Cover`)."""
    reaches: np.ndarray
    """Reaches the ceiling (:class:`app.enrich.wall_columns.Cover`)."""
    tall: np.ndarray
    """Full height, touching the ceiling or not (:class:`app.enrich.wall_columns.Cover`)."""
    occupied: np.ndarray
    """The column holds a leaf still to classify."""
    floor_columns: np.ndarray
    """The column holds a floor leaf."""


def mark_wall(wall_columns: np.ndarray, columns: ColumnImages,
              axis: int, core: tuple[int, int], band_cells: int, along: np.ndarray,
              opening_cells: int) -> None:
    """Mark the columns of one verified wall in ``wall_columns`` (in place).

    ``columns`` are the storey's column images. ``core`` [first, stop) are the rows of the wall's faces and
    the space between them, ``band_cells`` more on either side take noisy faces. A cell along the wall is wall
    where the band is full height, or where it lies in a gap of at most ``opening_cells`` between full-height
    cells and reaches the ceiling (a lintel over a door, the wall above a cupboard). There, core columns that
    are full height or reach the ceiling are wall, margin columns only when they reach the ceiling themselves:
    the side of a cupboard standing against the wall does not. A door is a gap with floor between the faces (a
    cupboard stands on the floor and hides it): there and at its jambs every occupied core column is wall,
    since the lintel underside and the jamb faces are all that lies between the faces of a wall. In such a
    gap, core columns that are tall but stop short of the ceiling are wall too: the wall behind the top of a
    stair flight is hidden by the flight over its last metre, and a stretch of wall between full-height wall
    is the same wall.
    """
    full, reaches, tall = columns.full, columns.reaches, columns.tall
    occupied, floor_columns = columns.occupied, columns.floor_columns
    first, stop = max(core[0] - band_cells, 0), core[1] + band_cells
    band_full = (full[first:stop] if axis == 0 else full[:, first:stop].T).any(axis=0)
    band_reaches = (reaches[first:stop] if axis == 0 else reaches[:, first:stop].T).any(axis=0)
    index = np.arange(along.shape[0])
    before = np.maximum.accumulate(np.where(band_full, index, -len(index)))
    after = np.minimum.accumulate(np.where(band_full, index, 2 * len(index))[::-1])[::-1]
    lintel = ~band_full & band_reaches & (after - before - 1 <= opening_cells)
    wall = (band_full | lintel) & along
    section = (slice(first, stop), wall) if axis == 0 else (wall, slice(first, stop))
    wall_columns[section] |= reaches[section]
    section = (slice(*core), wall) if axis == 0 else (wall, slice(*core))
    wall_columns[section] |= full[section]
    # the wall's top hidden behind the top of a stair flight: tall core columns in a short gap between
    # full-height stretches (not along them, where a tall locker's side may pair with the wall's face)
    hidden = ~band_full & (after - before - 1 <= opening_cells) & along
    section = (slice(*core), hidden) if axis == 0 else (hidden, slice(*core))
    wall_columns[section] |= tall[section]
    # a few columns of a face that a sparse scan or an occluding baluster left short, between wall columns
    core_view = wall_columns[slice(*core)] if axis == 0 else wall_columns[:, slice(*core)].T
    core_occupied = occupied[slice(*core)] if axis == 0 else occupied[:, slice(*core)].T
    core_view |= ndimage.binary_closing(core_view, structure=np.ones((1, 5), bool)) & core_occupied & along
    # and what lies between the two faces along full-height stretches (noise off a jamb's face, say), not in
    # a door, where a doorstop stands between the jambs
    below = np.logical_or.accumulate(core_view, axis=0)
    between = below & np.logical_or.accumulate(core_view[::-1], axis=0)[::-1]
    core_view |= between & core_occupied & band_full
    # not along full-height stretches, where the "two faces" may be a wall and a cupboard front against it
    core_floor = floor_columns[slice(*core)] if axis == 0 else floor_columns[:, slice(*core)].T
    floor_between = core_floor.any(axis=0)
    opening = ndimage.binary_dilation(lintel & along & floor_between, iterations=JAMB_CELLS)
    section = (slice(*core), opening) if axis == 0 else (opening, slice(*core))
    wall_columns[section] |= occupied[section]


def pillar_columns(full: np.ndarray, *, frame: OctreeFrame, cfg: WallConfig) -> np.ndarray:
    """(shape) bool: connected full-height columns whose footprint fits in ``max_pillar_side_m`` squared."""
    labels, _ = ndimage.label(full, structure=np.ones((3, 3), bool))
    boxes = ndimage.find_objects(labels)
    # the neighbour union in column_cover widens a footprint by one column on each side
    limit = frame.in_cells(cfg.max_pillar_side_m) + 2
    small = [b is not None and max(b[0].stop - b[0].start, b[1].stop - b[1].start) <= limit for b in boxes]
    return np.array([False, *small], dtype=bool)[labels]

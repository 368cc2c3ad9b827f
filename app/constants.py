"""Domain tables as constants (laspy ``point/dims.py`` style): class codes, extra dimensions, limits."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class LeafClass(IntEnum):
    """LAS classification codes written by octonav (LAS 1.4 user-definable range); also ``leaves.class``."""

    UNCLASSIFIED = 1
    FLOOR = 64
    CEILING = 65
    WALL = 66
    STAIR = 67
    OBSTACLE = 68


#: class code -> lower-case name used in JSON, the API and evaluation tables
CLASS_NAMES: dict[int, str] = {int(c): c.name.lower() for c in LeafClass}

#: name of the per-point extra dimension carrying the storey number (int16, -1 = none)
STOREY_DIMENSION = "storey"
NO_STOREY = -1

#: deepest octree level whose Morton code still fits a signed 64-bit integer (3 bits per level)
MAX_OCTREE_DEPTH = 21

@dataclass(frozen=True)
class Direction:
    """A straight flight's ascent (run) direction along an axis of the local frame, named ``+x``, ``-y``..."""

    name: str
    axis: int
    """0 for x, 1 for y."""
    sign: int
    """+1 up the axis, -1 down it."""

    @property
    def unit_xy(self) -> tuple[int, int]:
        """The unit run vector (dx, dy) in the local frame.

        >>> DIRECTIONS["-y"].unit_xy, DIRECTIONS["+x"].axis
        ((0, -1), 0)
        """
        return (self.sign, 0) if self.axis == 0 else (0, self.sign)


#: the four ascent directions of straight flights by name (``Flight.direction``, ``summary.json``)
DIRECTIONS: dict[str, Direction] = {
    d.name: d
    for d in (Direction("+x", 0, 1), Direction("-x", 0, -1), Direction("+y", 1, 1), Direction("-y", 1, -1))
}

#: Dutch Bouwbesluit 2012 staircase limits (thesis Table 3.1, "other" buildings)
MAX_RISER_M = 0.21
MIN_TREAD_M = 0.185
MIN_STAIR_WIDTH_M = 0.80

"""Scores of a processed real capture against a hand annotation (storey heights, wall boxes, ceiling plane).

Real scans carry no per-point truth; the annotation states what a user expects of a few unambiguous parts:
the storeys' floor and ceiling heights, boxes round walls that must come out as wall, and the main ceiling
plane that must come out as ceiling. The annotation format is that of ``tests/data/real/annotations.json``::

    {"storeys": [{"floor_z": .., "ceiling_z": ..}], "height_tolerance_m": ..,
     "walls": {"name": [x0, y0, z0, x1, y1, z1], ...},
     "ceiling_plane_z": .., "ceiling_half_thickness_m": ..}

Every key but ``storeys`` is optional.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from app.constants import LeafClass

#: storey heights match within this when the annotation does not say [m]
DEFAULT_HEIGHT_TOLERANCE_M = 0.10


@dataclass(frozen=True)
class CaptureScore:
    """How one processed capture compares with its annotation.

    ``storeys_expected`` / ``storeys_found`` count walkable levels (landings excluded); ``heights_right``
    is True when every expected storey has a found one within the tolerance (floor and ceiling);
    ``wall_fraction`` maps each annotated wall to the share of its points labelled wall;
    ``ceiling_fraction`` is the share of the ceiling plane's points labelled ceiling (None: not annotated).
    """

    storeys_expected: int
    storeys_found: int
    heights_right: bool
    wall_fraction: dict[str, float]
    ceiling_fraction: float | None
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "storeys_expected": self.storeys_expected, "storeys_found": self.storeys_found,
            "heights_right": self.heights_right, "wall_fraction": self.wall_fraction,
            "ceiling_fraction": self.ceiling_fraction, "warnings": list(self.warnings),
        }


def _fraction(mask: np.ndarray, classification: np.ndarray, code: int) -> float:
    n = int(mask.sum())
    return float(np.count_nonzero(classification[mask] == code)) / n if n else float("nan")


def score_capture(xyz: np.ndarray, classification: np.ndarray, summary: dict[str, Any],
                  annotation: dict[str, Any]) -> CaptureScore:
    """Compare one processed capture with its annotation.

    Parameters
    ----------
    xyz : (n, 3) float64
        Input coordinates of the labelled points (``labelled.laz``).
    classification : (n,) uint8
        Their class codes.
    summary : dict
        ``summary.json`` of the same run.
    annotation : dict
        One entry of the annotation file (format in the module docstring).

    Returns
    -------
    CaptureScore
    """
    tolerance = float(annotation.get("height_tolerance_m", DEFAULT_HEIGHT_TOLERANCE_M))
    found = [s for s in summary["storeys"] if not s["landing"]]
    expected = annotation["storeys"]

    def matches(f: dict[str, Any], e: dict[str, Any]) -> bool:
        floor_off, ceiling_off = abs(f["floor_z"] - e["floor_z"]), abs(f["ceiling_z"] - e["ceiling_z"])
        return floor_off <= tolerance and ceiling_off <= tolerance

    heights_right = len(found) == len(expected) and all(any(matches(f, e) for f in found) for e in expected)
    walls = {}
    for name, box in annotation.get("walls", {}).items():
        lo, hi = np.asarray(box[:3], float), np.asarray(box[3:], float)
        inside = np.all((xyz >= lo) & (xyz <= hi), axis=1)
        walls[name] = _fraction(inside, classification, LeafClass.WALL)
    ceiling = None
    if "ceiling_plane_z" in annotation:
        band = np.abs(xyz[:, 2] - float(annotation["ceiling_plane_z"])) <= float(
            annotation["ceiling_half_thickness_m"])
        ceiling = _fraction(band, classification, LeafClass.CEILING)
    return CaptureScore(len(expected), len(found), heights_right, walls, ceiling,
                        tuple(summary.get("warnings", ())))

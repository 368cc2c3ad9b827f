"""The building's local frame: input coordinates turned onto the building's axes and shifted to its corner.

Below every stage and every consumer (storage, routing, API, viewer): they all map between the input
coordinates of a cloud and the local frame its octree, leaves and graph live in with this one object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from app import align

_PIVOT = np.zeros(2)


@dataclass(frozen=True)
class LocalFrame:
    """Input coordinates -> local frame: ``local = R(-rotation) @ (xyz - origin)``."""

    origin: np.ndarray
    """(3,) float64, input coordinates of the local origin (the cloud minimum)."""
    rotation_rad: float
    """Rotation about z that aligns the building with the axes."""

    @classmethod
    def from_degrees(cls, origin_xyz: Any, rotation_deg: float) -> LocalFrame:
        """The frame as it is stored: origin (3,) and rotation in degrees (buildings row, summary.json)."""
        return cls(origin=np.asarray(origin_xyz, np.float64), rotation_rad=math.radians(float(rotation_deg)))

    def to_local(self, xyz: np.ndarray) -> np.ndarray:
        return align.rotate_about_z(xyz - self.origin, -self.rotation_rad, _PIVOT)

    def to_local_columns(self, xyz: np.ndarray) -> np.ndarray:
        """:meth:`to_local` with the same values, column-major and faster (for the whole cloud)."""
        return align.to_local_columns(xyz, self.origin, -self.rotation_rad)

    def to_input(self, local: np.ndarray) -> np.ndarray:
        return (
            align.rotate_about_z(np.asarray(local, dtype=np.float64), self.rotation_rad, _PIVOT) + self.origin
        )

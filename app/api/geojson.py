"""Leaves and graph rows (local frame) as GeoJSON features in the building's input coordinates."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.constants import CLASS_NAMES
from app.frame import LocalFrame

_DIGITS = 4


def _rounded(values: np.ndarray) -> list[Any]:
    return np.round(values, _DIGITS).tolist()


def leaf_features(page: dict[str, np.ndarray], frame: LocalFrame) -> list[dict[str, Any]]:
    """One Feature per leaf: its footprint square (rotated into input coordinates) at its bottom height.

    ``page`` holds the columns of :func:`app.db.feature_repository.leaves_page` ((k,) and (k, 3) arrays).
    """
    lo, hi = page["lo"], page["hi"]
    k = lo.shape[0]
    # corners counter-clockwise in the local frame, closed ring: (k, 5, 3)
    pick_x, pick_y = np.array([0, 1, 1, 0, 0]), np.array([0, 0, 1, 1, 0])
    boxes = np.stack([lo, hi], axis=1)
    corners = np.stack([boxes[:, pick_x, 0], boxes[:, pick_y, 1], np.repeat(lo[:, 2:3], 5, axis=1)], axis=2)
    ring = frame.to_input(corners.reshape(-1, 3)).reshape(k, 5, 3)
    z0 = float(frame.origin[2])
    normal = page["normal"].copy()
    cos, sin = np.cos(frame.rotation_rad), np.sin(frame.rotation_rad)
    normal[:, :2] = np.column_stack(
        [cos * normal[:, 0] - sin * normal[:, 1], sin * normal[:, 0] + cos * normal[:, 1]]
    )
    rings, z_min, z_max = _rounded(ring), _rounded(lo[:, 2] + z0), _rounded(hi[:, 2] + z0)
    normals = [None if np.isnan(n).any() else n for n in np.round(normal, 4).tolist()]
    return [
        {
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": [rings[i]]},
            "properties": {
                "level": int(page["level"][i]),
                "code": int(page["code"][i]),
                "class": int(page["class"][i]),
                "class_name": CLASS_NAMES.get(int(page["class"][i]), "unknown"),
                "storey": None if page["storey"][i] < 0 else int(page["storey"][i]),
                "point_count": int(page["point_count"][i]),
                "z_min": z_min[i],
                "z_max": z_max[i],
                "normal": normals[i],
            },
        }
        for i in range(k)
    ]

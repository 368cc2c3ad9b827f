"""The scanner trajectory: ``NAME.traj.las`` (or ``.traj.laz``) beside ``NAME.las``/``NAME.laz``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.config import IngestConfig
from app.errors import InvalidPointCloud, InvalidTrajectory
from app.io.las import read_xyz_checked

TRAJECTORY_SUFFIX = ".traj"
POINT_CLOUD_SUFFIXES = (".las", ".laz")


def find_trajectory(input_path: str | Path) -> Path | None:
    """Return the trajectory file beside a point cloud, or None when there is none.

    >>> find_trajectory("/nonexistent/scan.laz") is None
    True
    """
    path = Path(input_path)
    stem = path.name[: -len(path.suffix)] if path.suffix.lower() in POINT_CLOUD_SUFFIXES else path.name
    for suffix in POINT_CLOUD_SUFFIXES:
        candidate = path.with_name(stem + TRAJECTORY_SUFFIX + suffix)
        if candidate.is_file():
            return candidate
    return None


def read_trajectory(path: str | Path, cfg: IngestConfig) -> np.ndarray:
    """Read the scanner positions of a trajectory LAS/LAZ file.

    Same validation as :func:`~app.io.las.read_point_cloud`, except that a trajectory may be flat (a scan
    of one storey walks at one height).

    Returns
    -------
    ndarray of float64, shape (m, 3)
        Scanner positions in input coordinates, in file order.

    Raises
    ------
    InvalidTrajectory
        One line naming the file and the broken rule.
    """
    try:
        xyz, _ = read_xyz_checked(path, cfg, min_z_extent_m=0.0)
    except InvalidTrajectory:
        raise
    except InvalidPointCloud as error:
        raise InvalidTrajectory(f"trajectory {error}") from error
    return xyz

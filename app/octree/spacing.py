"""The point spacing of a scan's surfaces and the leaf size it supports.

A leaf of the octree is a sample of the surface it lies on. Below about two points per leaf, most leaves of a
floor or wall are empty and every stage that reads surfaces from leaves (normals, storeys, walls, the walkable
raster) sees holes rather than planes. The density of a scan is a property of the capture (scanner, speed,
range), so octonav measures it and coarsens the leaf for a sparse scan instead of asking each stage to bridge
holes of a size it does not know.

The measure: points per occupied probe cell (``probe_m`` cubes) at the median, over a strided subset of the
points. A surface crosses most of its probe cells through their full cross-section, so the median count over
the cell's face area is the surface density; clutter, corners and the cells at the scanner's feet are in the
tails the median ignores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.arrays import unique_ints_counts
from app.config import OctreeConfig
from app.frame import cells_containing


@dataclass(frozen=True)
class SurfaceSpacing:
    """The measured sampling of a scan's surfaces and the leaf size chosen for it."""

    density_per_m2: float
    """Median surface density [points / m^2]."""
    leaf_size_m: float
    """Leaf edge the octree is built with [m]."""

    @property
    def spacing_m(self) -> float:
        """Mean distance between neighbouring points on a surface [m]."""
        return 1.0 / math.sqrt(self.density_per_m2) if self.density_per_m2 > 0 else math.inf


def surface_density(xyz: np.ndarray, *, probe_m: float, max_samples: int) -> float:
    """Median surface density of a point cloud [points / m^2].

    Parameters
    ----------
    xyz : (n, 3) float
        Points in any metric frame; column-major arrays are fine.
    probe_m : float
        Edge of the probe cells [m].
    max_samples : int
        At most this many points (a regular stride through the file order) are counted.

    Returns
    -------
    float
        0 for an empty cloud.

    Examples
    --------
    >>> g = np.mgrid[0:4:0.05, 0:4:0.05].reshape(2, -1).T  # 400 points / m^2 on a plane
    >>> plane = np.c_[g, np.full(len(g), 0.1)]
    >>> round(surface_density(plane, probe_m=0.25, max_samples=10**6))
    400
    """
    n = len(xyz)
    if n == 0:
        return 0.0
    stride = max(1, math.ceil(n / max_samples))
    sample = np.asarray(xyz[::stride], np.float64)
    cells = cells_containing(sample, sample.min(axis=0), probe_m)
    dims = cells.max(axis=0) + 1
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    _, counts = unique_ints_counts(keys)
    return float(np.median(counts)) * stride / probe_m**2


def choose_leaf_size(xyz: np.ndarray, cfg: OctreeConfig) -> SurfaceSpacing:
    """The leaf size for ``xyz``: ``cfg.leaf_size_m``, coarsened to hold ``cfg.points_per_leaf`` points of a
    surface on average when the scan is sparser, up to ``cfg.max_leaf_size_m``; ``cfg.leaf_size_m`` itself
    when ``cfg.adaptive`` is off.

    Examples
    --------
    >>> g = np.mgrid[0:4:0.1, 0:4:0.1].reshape(2, -1).T  # 100 points / m^2
    >>> sparse = np.c_[g, np.full(len(g), 0.1)]
    >>> choose_leaf_size(sparse, OctreeConfig()).leaf_size_m
    0.15
    """
    density = surface_density(xyz, probe_m=cfg.density_probe_m, max_samples=cfg.density_max_samples)
    leaf = cfg.leaf_size_m
    if cfg.adaptive and density > 0:
        wanted = math.sqrt(cfg.points_per_leaf / density)
        # rounded up to whole centimetres: the same scan gives the same leaf whatever its noise
        leaf = min(max(leaf, math.ceil(wanted * 100 - 1e-9) / 100), max(leaf, cfg.max_leaf_size_m))
    return SurfaceSpacing(density_per_m2=density, leaf_size_m=float(leaf))

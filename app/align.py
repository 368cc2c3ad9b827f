"""Automatic Manhattan alignment: the building's rotation about z from the azimuths of its wall normals.

The thesis rotated its clouds by hand so that walls are parallel to x and y (its 1D wall histograms need it).
Here a coarse voxel pass fits a plane per voxel (:func:`app.enrich.normals.plane_fit`), keeps the voxels
whose plane is vertical, and histograms their normal azimuths modulo 90 degrees, weighted by point count and
planarity. In a Manhattan building the two wall families fold onto one peak; its refined position is the
rotation. The pipeline rotates the cloud by ``-angle`` into the local frame and maps every output back with
the stored angle (:func:`rotate_about_z` with ``+angle``).
"""

from __future__ import annotations

import math

import numpy as np

from app.arrays import unique_ints_inverse
from app.config import AlignConfig
from app.enrich.normals import plane_fit
from app.errors import InvalidPointCloud

# a voxel needs this many points for a plane that says more than its noise
_MIN_VOXEL_POINTS = 6
# voxel grids up to this many cells per sampled point are counted densely instead of via np.unique
_DENSE_CELLS_PER_POINT = 4
# points transformed per block by to_local_columns (temporaries of a block stay in the CPU cache)
_BLOCK_POINTS = 16_384


def estimate_rotation(xyz: np.ndarray, cfg: AlignConfig) -> float:
    """Rotation of the building's wall grid about z.

    Parameters
    ----------
    xyz : (n, 3) float array
        Point coordinates [m], any frame whose z is vertical.
    cfg : AlignConfig
        ``voxel_size_m``, ``max_normal_z``, ``bin_deg``, ``peak_window_deg``, ``max_points``.

    Returns
    -------
    float
        Angle in radians within (-pi/4, pi/4]: wall normals point along ``angle + k * pi/2``. Rotating the
        cloud by ``-angle`` makes the walls parallel to x and y. 0.0 when no vertical surface is found.

    Raises
    ------
    InvalidPointCloud
        If ``xyz`` is not an (n, 3) array.

    Examples
    --------
    A 4 m x 2 m wall along x, sampled every 2 cm and turned by 12 degrees:

    >>> along, up = np.meshgrid(np.arange(0.0, 4.0, 0.02), np.arange(0.0, 2.0, 0.02))
    >>> wall = np.column_stack([along.ravel(), np.zeros(along.size), up.ravel()])
    >>> turned = rotate_about_z(wall, math.radians(12.0), np.zeros(2))
    >>> round(math.degrees(estimate_rotation(turned, AlignConfig())), 1)
    12.0
    """
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise InvalidPointCloud(f"points must be an (n, 3) array, got shape {xyz.shape}")
    # a regular stride is deterministic: the same cloud always gives the same angle
    stride = max(1, math.ceil(xyz.shape[0] / cfg.max_points))
    # one gather into contiguous float64 columns; strided (n, 3) column access is memory bound
    x, y, z = np.array(xyz[::stride].T, dtype=np.float64, order="C")
    if x.shape[0] < _MIN_VOXEL_POINTS:
        return 0.0
    # the angle does not depend on where the cloud sits: work near the origin (georeferenced input is large)
    x -= x.min()
    y -= y.min()
    # A plane clipped by an oblique voxel is pulled towards the voxel axes; the second pass measures the
    # small residual in a frame already aligned to the first estimate, where that pull vanishes.
    first_deg = _wall_azimuth_deg(x, y, z, cfg)
    if first_deg is None:
        return 0.0
    x, y = _rotate_xy(x, y, -math.radians(first_deg), float(x.mean()), float(y.mean()))
    residual_deg = _wall_azimuth_deg(x, y, z, cfg) or 0.0
    return math.radians(_fold_to_half_quadrant(first_deg + _fold_to_half_quadrant(residual_deg)))


def _wall_azimuth_deg(x: np.ndarray, y: np.ndarray, z: np.ndarray, cfg: AlignConfig) -> float | None:
    """Peak azimuth (mod 90 degrees) of vertical voxel planes, None without any vertical plane."""
    counts, sums, outer = _voxel_sums((x, y, z), cfg.voxel_size_m)
    normals, planarity = plane_fit(counts, sums, outer, min_points=_MIN_VOXEL_POINTS)
    vertical = (planarity > 0) & (np.abs(normals[:, 2]) <= cfg.max_normal_z)
    if not vertical.any():
        return None
    azimuth_deg = np.degrees(np.arctan2(normals[vertical, 1], normals[vertical, 0]).astype(np.float64)) % 90.0
    weights = counts[vertical] * planarity[vertical].astype(np.float64)
    return _circular_peak(azimuth_deg, weights, cfg)


def rotate_about_z(xyz: np.ndarray, angle_rad: float, centre: np.ndarray) -> np.ndarray:
    """Rotate points counter-clockwise by ``angle_rad`` about the vertical axis through ``centre``.

    Parameters
    ----------
    xyz : (n, 3) float array
    angle_rad : float
    centre : (2,) or (3,) float array
        Pivot; only its x and y are used (z is unchanged by the rotation).

    Returns
    -------
    (n, 3) float64 array
        New array; ``rotate_about_z(rotate_about_z(p, a, c), -a, c)`` equals ``p`` up to rounding.

    Examples
    --------
    >>> rotate_about_z(np.array([[2.0, 1.0, 5.0]]), math.pi / 2, np.array([1.0, 1.0])).round(12).tolist()
    [[1.0, 2.0, 5.0]]
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    out = np.empty_like(xyz)
    out[:, 0], out[:, 1] = _rotate_xy(xyz[:, 0], xyz[:, 1], angle_rad, float(centre[0]), float(centre[1]))
    out[:, 2] = xyz[:, 2]
    return out


def to_local_columns(xyz: np.ndarray, origin: np.ndarray, angle_rad: float) -> np.ndarray:
    """``rotate_about_z(xyz - origin, angle_rad, 0)`` bit for bit, in blocks and stored column by column.

    The blocks' temporaries stay in the CPU cache (2.5x less CPU on 5 M points than the whole-array form),
    and the column-major result makes every later per-axis pass (bounds, cell codes, sums) contiguous.

    Parameters
    ----------
    xyz : (n, 3) float array
        Points [m].
    origin : (3,) float array
        Subtracted before the rotation [m].
    angle_rad : float
        Counter-clockwise rotation about the vertical axis through ``origin``.

    Returns
    -------
    (n, 3) float64 array, Fortran-ordered
        The rotated points relative to ``origin``.

    Examples
    --------
    >>> points = np.array([[2.0, 1.0, 5.0], [3.0, -1.0, 0.5]])
    >>> same = rotate_about_z(points - [1.0, 0.0, 0.5], 0.3, np.zeros(2))
    >>> bool(np.array_equal(to_local_columns(points, np.array([1.0, 0.0, 0.5]), 0.3), same))
    True
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64)
    cos_a, sin_a = math.cos(angle_rad), math.sin(angle_rad)
    columns = np.empty((3, xyz.shape[0]), dtype=np.float64)
    for start in range(0, xyz.shape[0], _BLOCK_POINTS):
        stop = start + _BLOCK_POINTS
        relative = xyz[start:stop] - origin
        x, y = relative[:, 0], relative[:, 1]
        # the operations and their order of _rotate_xy about a zero pivot, so the result is the same
        out_x, out_y = columns[0, start:stop], columns[1, start:stop]
        np.multiply(x, cos_a, out=out_x)
        out_x -= sin_a * y
        np.multiply(x, sin_a, out=out_y)
        out_y += cos_a * y
        columns[2, start:stop] = relative[:, 2]
    return columns.T


def _rotate_xy(
    x: np.ndarray, y: np.ndarray, angle_rad: float, cx: float, cy: float
) -> tuple[np.ndarray, np.ndarray]:
    cos_a, sin_a = math.cos(angle_rad), math.sin(angle_rad)
    dx, dy = x - cx, y - cy
    return cx + cos_a * dx - sin_a * dy, cy + sin_a * dx + cos_a * dy


def _voxel_sums(
    columns: tuple[np.ndarray, np.ndarray, np.ndarray], voxel_size_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point count, coordinate sums and outer-product sums per occupied voxel (coordinates from the minimum).

    Works on contiguous 1D columns: axis-0 reductions over an (n, 3) array are ~10x slower.
    """
    from app.frame import cells_containing  # app.frame imports this module (rotations) at its top

    relative = [values - values.min() for values in columns]
    cells = [cells_containing(values, 0.0, voxel_size_m) for values in relative]
    extent = [int(cell.max()) + 1 for cell in cells]
    key = (cells[2] * extent[1] + cells[1]) * extent[0] + cells[0]
    n_cells = extent[0] * extent[1] * extent[2]
    if n_cells <= _DENSE_CELLS_PER_POINT * key.shape[0]:
        # a coarse grid is small enough to count into directly (the sort in np.unique is the slow part);
        # renumbering the occupied cells keeps the weighted counts below in cache
        occupied = np.bincount(key, minlength=n_cells) > 0
        voxel = (np.cumsum(occupied) - 1)[key]
    else:
        _, voxel = unique_ints_inverse(key)
    n_voxels = int(voxel.max()) + 1
    counts = np.bincount(voxel, minlength=n_voxels)
    sums = np.stack([np.bincount(voxel, values, n_voxels) for values in relative], axis=1)
    outer = np.stack(
        [np.bincount(voxel, relative[a] * relative[b], n_voxels)
         for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))],
        axis=1,
    )
    return counts, sums, outer


def _circular_peak(angles_deg: np.ndarray, weights: np.ndarray, cfg: AlignConfig) -> float:
    """Weighted histogram peak of angles with period 90 degrees, refined by the weighted median around it.

    The median, unlike a mean, is not pulled by the tilted normals of voxels that mix a wall with a floor or
    a corner; those spread to one side of the sharp peak of clean wall voxels.
    """
    bin_deg = 90.0 / max(1, round(90.0 / cfg.bin_deg))
    n_bins = round(90.0 / bin_deg)
    bins = (angles_deg / bin_deg).astype(np.int64) % n_bins
    histogram = np.bincount(bins, weights=weights, minlength=n_bins)
    # a 3-bin circular smoothing keeps a peak that straddles two bins whole
    smoothed = histogram + np.roll(histogram, 1) + np.roll(histogram, -1)
    peak_deg = (float(np.argmax(smoothed)) + 0.5) * bin_deg
    offset = (angles_deg - peak_deg + 45.0) % 90.0 - 45.0
    near = np.abs(offset) <= cfg.peak_window_deg
    order = np.argsort(offset[near])
    cumulative = np.cumsum(weights[near][order])
    median = offset[near][order][np.searchsorted(cumulative, 0.5 * cumulative[-1])]
    return peak_deg + float(median)


def _fold_to_half_quadrant(angle_deg: float) -> float:
    """Map an angle with period 90 degrees into (-45, 45]."""
    folded = angle_deg % 90.0
    return folded - 90.0 if folded > 45.0 else folded

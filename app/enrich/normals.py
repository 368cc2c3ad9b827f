"""Per-leaf plane normals from the point sums of a leaf and its six face neighbours.

A full leaf stores ``n``, ``Σx`` and ``Σxxᵀ`` of its points, so the covariance of any union of leaves is
``S/n - m mᵀ`` without a second pass over the points. The normal of a leaf is the eigenvector of the smallest
eigenvalue of the covariance of the leaf together with its face neighbours (thesis 3.2.3: a single 5 cm
leaf holds too few points for a stable plane).

Eigen-decomposition uses the closed form for symmetric 3x3 matrices (trigonometric eigenvalues, eigenvector
from cross products of the rows of ``C - λI``). ``numpy.linalg.eigh`` on a stacked ``(n, 3, 3)`` array loops
over LAPACK calls and is about 15x slower at 2 M leaves; the tests compare both.

Numerical note: the sums are in float64 relative to the octree origin, so the cancellation in
``S/n - m mᵀ`` costs about ``eps * extent²`` (4e-10 m² at a 2 km extent), far below the in-plane variance of a
leaf neighbourhood (~1e-3 m²); no per-leaf re-centring is needed. The centred covariance, scaled by its trace,
is decomposed in float32.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

ORIENT_UNKNOWN = 0
"""Too few points or no dominant plane: the orientation is not known."""
ORIENT_HORIZONTAL = 1
"""Normal within the horizontal tolerance of vertical (floors, ceilings, treads, table tops)."""
ORIENT_VERTICAL = 2
"""Normal within the vertical tolerance of horizontal (walls, risers, cupboard fronts)."""
ORIENT_OTHER = 3
"""A plane that is neither horizontal nor vertical (slopes, edges, clutter)."""

# axis pairs of the outer-product sum columns: xx, xy, xz, yy, yz, zz (as FullLeaves.sum_outer)
_OUTER_AXES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))

_SQRT3 = np.float32(math.sqrt(3.0))

LEAF_CHUNK = 16_384
"""Leaves fitted per block: the ~40 temporaries of a block stay in the CPU cache (about twice as fast)."""


def plane_fit(
    counts: np.ndarray, sum_xyz: np.ndarray, sum_outer: np.ndarray, *, min_points: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """Fit one plane per group of points given as sums.

    Parameters
    ----------
    counts : (n,) integer array
        Points per group.
    sum_xyz : (n, 3) float64 array
        Sums of x, y, z [m].
    sum_outer : (n, 6) float64 array
        Sums of xx, xy, xz, yy, yz, zz [m²].
    min_points : int
        Groups with fewer points get a zero normal and zero planarity.

    Returns
    -------
    normals : (n, 3) float32 array
        Unit normals with ``n_z >= 0`` (the sign of a scanned surface is not knowable from its points);
        zero where the fit is undefined.
    planarity : (n,) float32 array
        ``(λ2 - λ3) / λ1`` for eigenvalues ``λ1 >= λ2 >= λ3``: 1 for a flat patch, 0 for a line, an isotropic
        blob or an undefined fit. Accurate to about 3e-4 (float32 eigenvalues; normals to about 1e-3 rad even
        for nearly degenerate spreads).

    Examples
    --------
    >>> pts = np.array([[0, 0, 1.0], [1, 0, 1], [0, 1, 1], [1, 1, 1]])
    >>> outer = np.einsum("ni,nj->ij", pts, pts)[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    >>> n, p = plane_fit(np.array([4]), pts.sum(0)[None], outer[None])
    >>> n.round(6).tolist(), p.round(3).tolist()
    ([[0.0, 0.0, 1.0]], [1.0])
    """
    packed = np.column_stack([np.asarray(counts, dtype=np.float64), sum_xyz, sum_outer])
    return _fit_blocks(packed, None, min_points)


def _fit_blocks(
    packed: np.ndarray, neighbours: np.ndarray | None, min_points: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fit per block of ``LEAF_CHUNK`` rows of ``packed`` (count, 3 sums, 6 outer sums), each row summed with
    the rows ``neighbours`` points to (index ``len(packed) - 1`` is an all-zero row for "no neighbour")."""
    n = packed.shape[0] - (neighbours is not None)
    normals = np.empty((n, 3), dtype=np.float32)
    planarity = np.empty(n, dtype=np.float32)

    def fit(start: int) -> None:
        block = slice(start, min(start + LEAF_CHUNK, n))
        sums = packed[block].copy()
        if neighbours is not None:
            # gathering block by block keeps the summed rows in cache; the six neighbours of a leaf are
            # near it in Morton order, so the gathered rows mostly are too
            for direction in range(6):
                sums += np.take(packed, neighbours[block, direction], axis=0)
        # one contiguous row per quantity: the fit's elementwise passes then run at full speed
        columns = np.ascontiguousarray(sums.T)
        normals[block], planarity[block] = _fit_block(columns[0], columns[1:4], columns[4:], min_points)

    # numpy releases the GIL in these elementwise passes, so blocks fit in parallel on every core
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(fit, range(0, n, LEAF_CHUNK)))
    return normals, planarity


def _fit_block(
    counts: np.ndarray, sum_xyz: np.ndarray, sum_outer: np.ndarray, min_points: int
) -> tuple[np.ndarray, np.ndarray]:
    """Plane fit of one block given as rows: counts (b,), sums (3, b), outer sums (6, b)."""
    # Masks are applied by arithmetic, not np.where: with the random masks of real data np.where costs
    # ten times a multiplication, and it was the largest part of the fit.
    enough = counts >= max(min_points, 1)
    inverse_n = 1.0 / np.maximum(counts, 1.0)
    mean = [sum_xyz[axis] * inverse_n for axis in range(3)]
    cov = [sum_outer[column] * inverse_n - mean[a] * mean[b] for column, (a, b) in enumerate(_OUTER_AXES)]
    # The cancellation in S/n - m m^T needs float64; the eigen-decomposition of the centred covariance does
    # not, and float32 halves its cost. Dividing by the trace first keeps every scale of leaf far from the
    # float32 range limits (normals and planarity do not change with the scale).
    trace = cov[0] + cov[3] + cov[5]
    inverse_trace = 1.0 / (trace + (trace <= 0))
    a00, a01, a02, a11, a12, a22 = ((entry * inverse_trace).astype(np.float32) for entry in cov)
    largest, middle, smallest = _symmetric_eigenvalues(a00, a01, a02, a11, a12, a22)
    defined = enough & (largest > 0)
    planarity = np.clip((middle - smallest) / (largest + ~defined), 0.0, 1.0) * defined
    normals = _smallest_eigenvector(a00, a01, a02, a11, a12, a22, smallest)
    return normals * defined[:, None], planarity


def leaf_normals(
    counts: np.ndarray,
    sum_xyz: np.ndarray,
    sum_outer: np.ndarray,
    neighbours: np.ndarray,
    *,
    min_points: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """Normal and planarity of every full leaf from the sums of the leaf and its face neighbours.

    Parameters
    ----------
    counts, sum_xyz, sum_outer : arrays of shape (n,), (n, 3), (n, 6)
        Per-leaf sums as in :class:`app.octree.types.FullLeaves`.
    neighbours : (n, 6) integer array
        Index of the full face neighbour in each of the six directions, -1 where that neighbour is empty.
    min_points : int
        Neighbourhoods with fewer points get a zero normal and zero planarity (orientation unknown).

    Returns
    -------
    normals : (n, 3) float32 array
    planarity : (n,) float32 array
        See :func:`plane_fit`; a leaf's orientation is defined where ``planarity > 0``.

    Raises
    ------
    ValueError
        If ``neighbours`` is not ``(n, 6)`` or holds an index outside ``-1 .. n-1``.
    """
    n = counts.shape[0]
    if neighbours.shape != (n, 6):
        raise ValueError(f"neighbours must have shape ({n}, 6), got {neighbours.shape}")
    if n and (neighbours.min() < -1 or neighbours.max() >= n):
        raise ValueError("neighbours holds an index outside -1 .. n-1")
    packed = np.zeros((n + 1, 10), dtype=np.float64)
    packed[:n, 0] = counts
    packed[:n, 1:4] = sum_xyz
    packed[:n, 4:] = sum_outer
    return _fit_blocks(packed, np.where(neighbours >= 0, neighbours, n), min_points)


def classify_orientation(
    normals: np.ndarray,
    valid: np.ndarray,
    *,
    horizontal_tolerance_deg: float,
    vertical_tolerance_deg: float,
) -> np.ndarray:
    """Orientation class of each leaf's surface.

    Parameters
    ----------
    normals : (n, 3) float array
        Unit normals.
    valid : (n,) bool array
        Where the normal is trusted (e.g. ``planarity > 0`` from :func:`leaf_normals`); zero normals are
        unknown in any case.
    horizontal_tolerance_deg, vertical_tolerance_deg : float
        Largest angle between the normal and the z axis for a horizontal surface, and between the normal and
        the xy plane for a vertical surface [degrees].

    Returns
    -------
    (n,) int8 array
        ``ORIENT_HORIZONTAL``, ``ORIENT_VERTICAL``, ``ORIENT_OTHER`` or ``ORIENT_UNKNOWN`` (not valid).

    Examples
    --------
    >>> n = np.array([[0, 0, 1.0], [1, 0, 0], [0.7071, 0, 0.7071], [0, 0, 1]])
    >>> classify_orientation(n, np.array([True, True, True, False]),
    ...                      horizontal_tolerance_deg=20, vertical_tolerance_deg=20).tolist()
    [1, 2, 3, 0]
    """
    normals = np.asarray(normals, dtype=np.float64)
    abs_nz = np.abs(normals[:, 2])
    orientation = np.full(abs_nz.shape[0], ORIENT_OTHER, dtype=np.int8)
    orientation[abs_nz >= math.cos(math.radians(horizontal_tolerance_deg))] = ORIENT_HORIZONTAL
    orientation[abs_nz <= math.sin(math.radians(vertical_tolerance_deg))] = ORIENT_VERTICAL
    # a zero normal (undefined fit) is never a wall, whatever ``valid`` says
    defined = np.asarray(valid, dtype=bool) & np.any(normals != 0, axis=1)
    orientation[~defined] = ORIENT_UNKNOWN
    return orientation


def _symmetric_eigenvalues(
    a00: np.ndarray, a01: np.ndarray, a02: np.ndarray, a11: np.ndarray, a12: np.ndarray, a22: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues (largest, middle, smallest) of symmetric 3x3 matrices given by their upper triangles.

    Trigonometric closed form (Smith 1961): the eigenvalues of ``B = (A - qI) / p`` are ``2 cos(phi + 2πk/3)``
    with ``cos(3 phi) = det(B) / 2``.
    """
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    off = a01 * a01 + a02 * a02 + a12 * a12
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    det_b = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    safe_p = p + (p == 0)
    phi = np.arccos(np.clip(det_b / (2 * safe_p * safe_p * safe_p), -1, 1)) / 3
    cos_phi = np.cos(phi)
    largest = q + 2 * p * cos_phi
    # cos(phi + 2π/3) from cos(phi), sin(phi) >= 0 for phi in [0, π/3]: one cosine instead of two
    smallest = q - p * (cos_phi + _SQRT3 * np.sqrt(np.maximum(1 - cos_phi * cos_phi, 0)))
    return largest, 3.0 * q - largest - smallest, smallest


def _smallest_eigenvector(
    a00: np.ndarray,
    a01: np.ndarray,
    a02: np.ndarray,
    a11: np.ndarray,
    a12: np.ndarray,
    a22: np.ndarray,
    smallest: np.ndarray,
) -> np.ndarray:
    """(n, 3) unit eigenvector of ``smallest``: the longest cross product of two rows of ``A - λI``.

    The rows of ``A - λI`` span the plane orthogonal to the eigenvector, so any two independent rows give it
    by their cross product; the longest of the three products is the best conditioned.
    """
    d00, d11, d22 = a00 - smallest, a11 - smallest, a22 - smallest
    # r0 = (d00, a01, a02), r1 = (a01, d11, a12), r2 = (a02, a12, d22)
    candidates = (
        (a01 * a12 - a02 * d11, a02 * a01 - d00 * a12, d00 * d11 - a01 * a01),  # r0 x r1
        (a01 * d22 - a02 * a12, a02 * a02 - d00 * d22, d00 * a12 - a01 * a02),  # r0 x r2
        (d11 * d22 - a12 * a12, a12 * a02 - a01 * d22, a01 * a12 - d11 * a02),  # r1 x r2
    )
    lengths = [c[0] * c[0] + c[1] * c[1] + c[2] * c[2] for c in candidates]
    # 0/1 weights select the longest candidate (ties go to the first)
    second = (lengths[1] > lengths[0]) & (lengths[1] >= lengths[2])
    third = (lengths[2] > lengths[0]) & (lengths[2] > lengths[1])
    first = ~(second | third)
    best = [first * c0 + second * c1 + third * c2 for c0, c1, c2 in zip(*candidates, strict=True)]
    norm = np.sqrt(np.maximum(np.maximum(lengths[0], lengths[1]), lengths[2]))
    # fix the arbitrary sign so equal planes get equal normals
    scale = (1 - 2 * (best[2] < 0).astype(norm.dtype)) / (norm + (norm == 0))
    return np.stack([component * scale for component in best], axis=1)

"""Integer Morton locational codes (OctoMap-style key API, vectorised with numpy).

A node at level ``L`` (0 = root cube, ``depth`` = leaf size) has a code of ``3 L`` significant bits: one
octant digit per level, most significant digit first, digit = ``x + 2 y + 4 z`` (thesis Fig. 3.21: digits
>= 4 are upper octants). Equivalently the code interleaves the bits of the integer cell coordinates
``(i, j, k)`` at that level: bit ``3 b`` is bit ``b`` of ``i``, bit ``3 b + 1`` of ``j``, bit ``3 b + 2``
of ``k``. A code identifies a node only together with its level, so every call that depends on the level
takes it.
"""

from __future__ import annotations

import numpy as np

from app.constants import MAX_OCTREE_DEPTH
from app.errors import InvalidPointCloud
from app.frame import OctreeFrame, cell_corners, length_of_cells

BITS_PER_LEVEL = 3
"""Bits one octree level adds to a code (one octant digit)."""

AXIS_MASK = 0x1FFFFF
"""The 21 bits of one integer cell coordinate at the deepest allowed level."""

X_MASK = 0x1249249249249249
"""Code bits that hold the x coordinate (bit 0, 3, 6, ...); y is ``X_MASK << 1``, z ``X_MASK << 2``."""

AXIS_MASKS = (X_MASK, X_MASK << 1, X_MASK << 2)
"""Code bits of the x, y and z coordinate."""

# Magic-number bit spreading (and its reverse): each step moves groups of bits apart by the shift and keeps
# those selected by the mask, so 21 bits end up 3 apart after five steps without a loop over bits.
_SPREAD_STEPS = (
    (32, 0x001F00000000FFFF),
    (16, 0x001F0000FF0000FF),
    (8, 0x100F00F00F00F00F),
    (4, 0x10C30C30C30C30C3),
    (2, X_MASK),
)


_BLOCK = 16_384
"""Codes decoded per block."""


def level_mask(level: int | np.ndarray) -> np.ndarray:
    """Mask of the ``3 level`` significant bits of a code at ``level`` (int64, broadcast like ``level``)."""
    # Complement of the shifted all-ones word, so level 21 (63 bits) does not overflow int64.
    return ~(np.int64(-1) << (BITS_PER_LEVEL * np.asarray(level, dtype=np.int64)))


def _spread(values: np.ndarray) -> np.ndarray:
    """Insert two zero bits between consecutive bits of each value (int64 in, new int64 out)."""
    out = np.bitwise_and(values, AXIS_MASK, dtype=np.int64)
    shifted = np.empty_like(out)
    for shift, mask in _SPREAD_STEPS:
        np.left_shift(out, shift, out=shifted)
        np.bitwise_or(out, shifted, out=out)
        np.bitwise_and(out, mask, out=out)
    return out


def _compact(codes: np.ndarray) -> np.ndarray:
    """Reverse of :func:`_spread`: gather every third bit (from bit 0) into a dense integer (int64)."""
    out = np.bitwise_and(codes, X_MASK, dtype=np.int64)
    shifted = np.empty_like(out)
    masks = [mask for _, mask in _SPREAD_STEPS[:-1]][::-1] + [AXIS_MASK]
    for (shift, _), mask in zip(_SPREAD_STEPS[::-1], masks, strict=True):
        np.right_shift(out, shift, out=shifted)
        np.bitwise_or(out, shifted, out=out)
        np.bitwise_and(out, mask, out=out)
    return out


def encode(ijk: np.ndarray) -> np.ndarray:
    """Morton codes of integer cell coordinates, without bounds checks (fast path).

    Parameters
    ----------
    ijk : (n, 3) integer array
        Cell coordinates at the level the codes are meant for; each must be within ``0 .. 2**21 - 1``
        (higher bits are silently dropped, use :func:`encode_checked` for untrusted input).

    Returns
    -------
    (n,) int64
        Interleaved codes.

    Examples
    --------
    >>> encode(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [2, 0, 0]])).tolist()
    [1, 2, 4, 7, 8]
    """
    ijk = np.asarray(ijk)
    codes = _spread(ijk[:, 0])
    for axis in (1, 2):
        np.bitwise_or(codes, _spread(ijk[:, axis]) << axis, out=codes)
    return codes


def encode_checked(ijk: np.ndarray, depth: int) -> np.ndarray:
    """Like :func:`encode` but first checks every coordinate lies inside the root cube of ``depth`` levels.

    Raises
    ------
    InvalidPointCloud
        If ``depth`` is outside ``0 .. 21``, ``ijk`` is not (n, 3) integer, or a coordinate is negative or
        ``>= 2**depth``.

    Examples
    --------
    >>> encode_checked(np.array([[3, 3, 3]]), depth=2).tolist()
    [63]
    """
    if not 0 <= depth <= MAX_OCTREE_DEPTH:
        raise InvalidPointCloud(f"octree depth must be within 0..{MAX_OCTREE_DEPTH}, got {depth}")
    ijk = np.asarray(ijk)
    if ijk.ndim != 2 or ijk.shape[1] != 3 or not np.issubdtype(ijk.dtype, np.integer):
        raise InvalidPointCloud(f"cell coordinates must be an (n, 3) integer array, got {ijk.dtype} "
                                f"{ijk.shape}")
    if ijk.size and (ijk.min() < 0 or ijk.max() >= 2**depth):
        raise InvalidPointCloud(
            f"cell coordinates must be within 0..{2**depth - 1} at depth {depth}, "
            f"got range {ijk.min()}..{ijk.max()}; is the point outside the octree frame?"
        )
    return encode(ijk)


def decode(codes: np.ndarray) -> np.ndarray:
    """Integer cell coordinates of codes (at the codes' own level).

    Returns
    -------
    (n, 3) int32

    Examples
    --------
    >>> decode(np.array([7, 8, 63])).tolist()
    [[1, 1, 1], [2, 0, 0], [3, 3, 3]]
    """
    codes = np.asarray(codes, dtype=np.int64)
    ijk = np.empty((codes.shape[0], 3), dtype=np.int32)
    # Block-wise so the five passes of each axis run in the CPU cache (twice as fast on millions of codes).
    for start in range(0, codes.shape[0], _BLOCK):
        block = codes[start : start + _BLOCK]
        for axis in range(3):
            ijk[start : start + _BLOCK, axis] = _compact(block >> axis)
    return ijk


def node_size_m(level: int | np.ndarray, frame: OctreeFrame) -> np.ndarray:
    """Edge length of nodes at ``level`` [m] (float64, broadcast like ``level``)."""
    return length_of_cells(np.exp2(frame.depth - np.asarray(level, dtype=np.float64)), frame.leaf_size_m)


def node_bounds(
    codes: np.ndarray, levels: int | np.ndarray, frame: OctreeFrame
) -> tuple[np.ndarray, np.ndarray]:
    """Local-frame boxes of nodes.

    Parameters
    ----------
    codes : (n,) int64
    levels : int or (n,) integer
        Level of each code.
    frame : OctreeFrame

    Returns
    -------
    mins, maxs : (n, 3) float64
        Minimum and maximum corner [m].
    """
    size = np.broadcast_to(node_size_m(levels, frame), np.shape(codes))[:, None]
    mins = cell_corners(decode(codes), frame.origin, size)
    return mins, mins + size


def cell_centres(codes: np.ndarray, level: int | np.ndarray, frame: OctreeFrame) -> np.ndarray:
    """Local-frame centres of nodes at ``level``, (n, 3) float64 [m]."""
    mins, maxs = node_bounds(codes, level, frame)
    return 0.5 * (mins + maxs)


def parent(codes: np.ndarray, levels: int | np.ndarray) -> np.ndarray:
    """Codes of the parents (at ``levels - 1``) of nodes at ``levels``.

    Raises
    ------
    ValueError
        If a node is the root (level 0), which has no parent.

    Examples
    --------
    >>> parent(np.array([63, 8]), 2).tolist()
    [7, 1]
    """
    if np.any(np.asarray(levels) < 1):
        raise ValueError("the root cube (level 0) has no parent")
    return np.asarray(codes, dtype=np.int64) >> BITS_PER_LEVEL


def children(codes: np.ndarray | int) -> np.ndarray:
    """Codes of the eight children (one level deeper) of each node, in octant-digit order.

    Returns
    -------
    (n, 8) int64, or (8,) for a scalar code.

    Examples
    --------
    >>> children(1).tolist()
    [8, 9, 10, 11, 12, 13, 14, 15]
    """
    codes = np.asarray(codes, dtype=np.int64)
    return (codes[..., None] << BITS_PER_LEVEL) | np.arange(8, dtype=np.int64)


def deepest_range(codes: np.ndarray, levels: np.ndarray, depth: int) -> tuple[np.ndarray, np.ndarray]:
    """Half-open range ``[start, stop)`` of deepest-level codes covered by each node (int64 each).

    Nodes of a linear octree are disjoint exactly when their ranges are, and nested exactly when their
    ranges are, which turns containment queries into ``searchsorted``.
    """
    shift = BITS_PER_LEVEL * (depth - np.asarray(levels, dtype=np.int64))
    codes = np.asarray(codes, dtype=np.int64)
    return codes << shift, (codes + 1) << shift


def step(codes: np.ndarray, levels: int | np.ndarray, axis: int, sign: int) -> tuple[np.ndarray, np.ndarray]:
    """Same-level neighbour codes one cell along ``axis`` (0, 1, 2) in direction ``sign`` (+1 or -1).

    Dilated-integer arithmetic on the code's bits of one axis, so no decode/encode round trip.

    Returns
    -------
    neighbour_codes : (n,) int64
        Meaningless where ``inside`` is False.
    inside : (n,) bool
        Whether the neighbour lies inside the root cube.
    """
    codes = np.asarray(codes, dtype=np.int64)
    axis_bits = np.int64(AXIS_MASKS[axis]) & level_mask(levels)
    own = codes & axis_bits
    if sign > 0:
        inside = own != axis_bits
        moved = ((codes | ~axis_bits) + 1) & axis_bits
    else:
        inside = own != 0
        moved = (own - 1) & axis_bits
    return (codes & ~axis_bits) | moved, inside


def sort_codes(codes: np.ndarray, depth: int) -> tuple[np.ndarray, np.ndarray]:
    """Sort deepest-level codes (any values below ``8**depth``) and return ``(sorted_codes, order)``.

    ``codes[order] == sorted_codes``; the order among equal codes is unspecified.

    When code and point index fit one int64 together, a plain sort of ``code << index_bits | index`` replaces
    the argsort: numpy's SIMD sort of values is several times faster than any argsort (measured: 5 M keys
    0.08 s against 0.33 s default and 1.0 s stable argsort, 0.65 s for ``np.unique(return_inverse=True)``).
    """
    index_bits = max(int(codes.shape[0] - 1).bit_length(), 1)
    if BITS_PER_LEVEL * depth + index_bits > 63:
        order = np.argsort(codes)
        return codes[order], order
    packed = codes << index_bits
    packed |= np.arange(codes.shape[0], dtype=np.int64)
    packed.sort()
    order = packed & ((1 << index_bits) - 1)
    packed >>= index_bits
    return packed, order

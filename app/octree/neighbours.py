"""Face neighbours of octree leaves across levels (Vörös 2000), vectorised with ``searchsorted``.

Leaves of a linear octree are disjoint ranges of deepest-level codes. For each leaf and face direction the
same-size node across the face is one dilated-integer step away (:func:`app.octree.morton.step`); the leaf
whose range holds that node's first code is the equal-or-larger neighbour when it is at most as deep.
Smaller neighbours need no range scan: a smaller leaf touching a face of a larger one finds the larger one
as *its* equal-or-larger neighbour in the opposite direction, so reversing those edges yields them all.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from app.constants import MAX_OCTREE_DEPTH
from app.octree.morton import BITS_PER_LEVEL, decode, deepest_range, sort_codes, step
from app.octree.types import Octree, index_dtype

FACE_DIRECTIONS = ((0, -1), (0, 1), (1, -1), (1, 1), (2, -1), (2, 1))
"""(axis, sign) of face directions 0..5: -x, +x, -y, +y, -z, +z. The opposite of ``d`` is ``d ^ 1``."""


@dataclass(frozen=True)
class FaceEdges:
    """Directed face contacts between leaves, sorted by ``src``, then ``direction``, then ``dst``.

    Each touching pair appears twice, once from each side with opposite directions.
    """

    src: np.ndarray
    """(e,) int64, index of the leaf whose face is shared."""
    dst: np.ndarray
    """(e,) int64, index of the neighbour across that face."""
    direction: np.ndarray
    """(e,) int8, face of ``src`` (0..5, see ``FACE_DIRECTIONS``)."""

    def __len__(self) -> int:
        return int(self.src.shape[0])


def concatenated_leaves(octree: Octree) -> tuple[np.ndarray, np.ndarray]:
    """Codes (int64) and levels (int8) of full leaves followed by empty leaves: the index space of edges."""
    depth = octree.frame.depth
    codes = np.concatenate([octree.full.codes, octree.empty.codes])
    levels = np.concatenate([np.full(len(octree.full), depth, dtype=np.int8), octree.empty.levels])
    return codes, levels


def face_neighbours(codes: np.ndarray, levels: np.ndarray, depth: int) -> FaceEdges:
    """All face contacts between disjoint leaves of possibly different levels.

    Parameters
    ----------
    codes : (n,) int64
        Leaf codes, each at its own level.
    levels : (n,) integer
        Level of each leaf (0 .. depth). Leaves must not overlap; they need not tile the root cube (then
        only contacts between the given leaves are found).
    depth : int
        Deepest level of the octree.

    Returns
    -------
    FaceEdges
        For every leaf and face: the one equal-or-larger leaf across it, or all smaller leaves touching it.

    Examples
    --------
    Level-1 octant 0 beside the eight level-2 children of octant 1 (+x): it touches the four with x = 2.

    >>> codes = np.array([0] + list(range(8, 16)))
    >>> levels = np.array([1] + [2] * 8)
    >>> edges = face_neighbours(codes, levels, depth=2)
    >>> edges.dst[(edges.src == 0)].tolist(), edges.direction[edges.src == 0].tolist()
    ([1, 3, 5, 7], [1, 1, 1, 1])
    """
    codes = np.asarray(codes, dtype=np.int64)
    levels = np.asarray(levels, dtype=np.int64)
    start, stop = deepest_range(codes, levels, depth)
    sorted_start, order = sort_codes(start, depth)
    sorted_stop, sorted_levels = stop[order], levels[order]
    shift = BITS_PER_LEVEL * (depth - levels)
    index_bits = max(int(codes.shape[0] - 1).bit_length(), 1)
    parts = []
    for direction, (axis, sign) in enumerate(FACE_DIRECTIONS):
        across, inside = step(codes, levels, axis, sign)
        src = np.flatnonzero(inside)
        # Sorted queries make searchsorted walk the leaf array forwards (measured 15x faster than random).
        across_start, query_order = sort_codes(across[src] << shift[src], depth)
        src = src[query_order]
        position = np.searchsorted(sorted_start, across_start, side="right") - 1
        src_levels = levels[src]
        # The containing leaf is a neighbour only if it covers the whole same-size node across the face.
        contains = position >= 0
        contains &= (sorted_stop[position] > across_start) & (sorted_levels[position] <= src_levels)
        src, position = src[contains], position[contains]
        dst = order[position]
        parts.append(_edge_keys(src, direction, dst, index_bits))
        larger = sorted_levels[position] < src_levels[contains]
        parts.append(_edge_keys(dst[larger], direction ^ 1, src[larger], index_bits))
    return _edges_from_keys(np.concatenate(parts), index_bits)


def _edge_keys(src: np.ndarray, direction: int, dst: np.ndarray, index_bits: int) -> np.ndarray:
    """One int64 per edge ordered like (src, direction, dst), so one value sort orders the edge list."""
    return (((src << 3) | direction) << index_bits) | dst


def _edges_from_keys(keys: np.ndarray, index_bits: int) -> FaceEdges:
    # A value sort of packed keys is several times faster than a lexsort of three arrays; 2 * index_bits + 3
    # <= 63 holds up to 2**30 leaves, far beyond what fits in memory next to a point cloud.
    keys.sort()
    index_mask = (1 << index_bits) - 1
    return FaceEdges(
        src=keys >> (index_bits + 3),
        dst=keys & index_mask,
        direction=((keys >> index_bits) & 7).astype(np.int8),
    )


#: cells of the dense lookup grid of full_face_neighbours (int32, so 64 M cells = 256 MiB): a larger bounding
#: box is looked up in slabs of x-planes of at most this many cells
DENSE_LOOKUP_MAX_CELLS = 64 * 1024**2


def _dense_face_neighbours(
    cells: np.ndarray, shape: np.ndarray, slab_planes: int, neighbours: np.ndarray
) -> None:
    """Fill ``neighbours`` from a dense index grid of ``slab_planes`` x-planes at a time.

    Parameters
    ----------
    cells : (n, 3) int32
        Cell of each leaf, shifted so that every face neighbour lies inside ``[0, shape)``.
    shape : (3,) int64
        Cells of the box along x, y and z.
    slab_planes : int
        x-planes the grid holds (>= 3): each slab looks up the leaves of ``slab_planes - 2`` planes, whose
        x-neighbours lie in the planes on either side.
    neighbours : (n, 6) int32 or int64
        Output, -1 where there is no full leaf; written in place.
    """
    grid = np.full(slab_planes * int(shape[1] * shape[2]), -1, dtype=neighbours.dtype)
    # grid positions in int32 while the grid has fewer than 2**31 cells (half the temporaries of int64)
    strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=index_dtype(grid.shape[0]))
    if slab_planes >= shape[0]:  # the whole box: no slab bookkeeping
        order, x_sorted = None, None
    else:
        order = np.argsort(cells[:, 0], kind="stable")  # radix sort of small integers
        x_sorted = cells[order, 0]
    inner = slab_planes - 2
    with ThreadPoolExecutor(max_workers=min(6, os.cpu_count() or 1)) as pool:
        for x0 in range(1, max(int(shape[0]) - 1, 2), inner):
            if order is None or x_sorted is None:
                members, lookups, first_plane = np.arange(cells.shape[0]), slice(None), 0
            else:
                # leaves of planes x0-1 .. x0+inner go into the grid; those of x0 .. x0+inner-1 look up
                lo, a, b, hi = np.searchsorted(x_sorted, [x0 - 1, x0, x0 + inner, x0 + inner + 1])
                members, lookups, first_plane = order[lo:hi], slice(a - lo, b - lo), x0 - 1
            block = cells[members]
            block[:, 0] -= first_plane
            flat = block.astype(strides.dtype, copy=False) @ strides
            del block
            grid[flat] = members
            looking, at = members[lookups], flat[lookups]

            def look(direction: int, looking: np.ndarray = looking, at: np.ndarray = at) -> None:
                axis, sign = FACE_DIRECTIONS[direction]
                neighbours[looking, direction] = grid[at + sign * strides[axis]]

            # the six gathers are independent and numpy releases the GIL in them: one thread per core
            list(pool.map(look, range(6)))
            grid[flat] = -1


def full_face_neighbours(
    full_codes: np.ndarray, *, dense_max_cells: int = DENSE_LOOKUP_MAX_CELLS
) -> np.ndarray:
    """Same-level face neighbours among full leaves (the six cells sharing a face with each leaf).

    Parameters
    ----------
    full_codes : (n,) int64
        Strictly increasing codes, all at one level (``FullLeaves.codes``).
    dense_max_cells : int
        Bounding boxes of up to this many cells are answered from a dense index grid (one gather per
        direction, faster on a building); larger ones by binary search over the sorted codes.

    Returns
    -------
    (n, 6) int32 (int64 from 2**31 leaves, see :func:`~app.octree.types.index_dtype`)
        Index into ``full_codes`` of the neighbour in each direction of ``FACE_DIRECTIONS``, -1 where that
        cell is not a full leaf (or lies outside the root cube).

    Examples
    --------
    >>> full_face_neighbours(np.array([0, 1, 2])).tolist()
    [[-1, 1, -1, 2, -1, -1], [0, -1, -1, -1, -1, -1], [-1, -1, 0, -1, -1, -1]]
    >>> full_face_neighbours(np.array([0, 1, 2]), dense_max_cells=0).tolist()
    [[-1, 1, -1, 2, -1, -1], [0, -1, -1, -1, -1, -1], [-1, -1, 0, -1, -1, -1]]
    """
    full_codes = np.asarray(full_codes, dtype=np.int64)
    neighbours = np.full((full_codes.shape[0], 6), -1, dtype=index_dtype(full_codes.shape[0]))
    if full_codes.size == 0:
        return neighbours
    cells = decode(full_codes)  # int32: cell indices stay below 2**21
    low = cells.min(axis=0) - 1  # a one-cell margin keeps every neighbour lookup inside the grid
    shape = cells.max(axis=0).astype(np.int64) - low + 2
    plane_cells = int(shape[1] * shape[2])
    # a grid of whole x-planes: the box at once, or slabs of planes when it is larger than the budget (the
    # sorted-code search only where not even three planes fit; it is 15x slower on 8 M leaves)
    slab_planes = min(int(shape[0]), dense_max_cells // plane_cells)
    if slab_planes >= 3:
        cells -= low.astype(cells.dtype)
        _dense_face_neighbours(cells, shape, slab_planes, neighbours)
        return neighbours
    # Stepping at the deepest allowed level is exact for codes of any shallower level too: a step out of
    # the root cube lands on a code beyond the cube's range, which no leaf has.
    for direction, (axis, sign) in enumerate(FACE_DIRECTIONS):
        across, inside = step(full_codes, MAX_OCTREE_DEPTH, axis, sign)
        position = np.minimum(np.searchsorted(full_codes, across), full_codes.shape[0] - 1)
        hit = inside & (full_codes[position] == across)
        neighbours[hit, direction] = position[hit]
    return neighbours

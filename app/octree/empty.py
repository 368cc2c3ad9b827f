"""Maximal empty octants: the complement of the full leaves inside the root cube (Broersen et al. 2016)."""

from __future__ import annotations

import numpy as np

from app.octree.morton import BITS_PER_LEVEL, children
from app.octree.types import EmptyLeaves


def empty_leaves(full_codes: np.ndarray, depth: int) -> EmptyLeaves:
    """The largest octants that hold no full leaf, so that full and empty leaves tile the root cube.

    An octant at level ``L`` is a maximal empty leaf exactly when it holds no full leaf but its parent does.
    So, per level, the children of the occupied nodes one level up that are not occupied themselves are the
    empty leaves of that level (one loop over levels, vectorised within a level).

    Parameters
    ----------
    full_codes : (n,) int64
        Codes of the full leaves at level ``depth`` (any order, duplicates allowed).
    depth : int
        Deepest level of the octree.

    Returns
    -------
    EmptyLeaves
        Ordered by level, then code; the root cube itself (level 0) when there are no full leaves.

    Examples
    --------
    >>> empty = empty_leaves(np.array([0]), depth=1)
    >>> empty.codes.tolist(), empty.levels.tolist()
    ([1, 2, 3, 4, 5, 6, 7], [1, 1, 1, 1, 1, 1, 1])
    """
    full_codes = np.asarray(full_codes, dtype=np.int64)
    if full_codes.size == 0:
        return EmptyLeaves(codes=np.zeros(1, dtype=np.int64), levels=np.zeros(1, dtype=np.int8))
    # Occupied nodes per level, from the leaves up: a node is occupied when one of its children is.
    # np.sort + a linear pass: np.unique hashes and is ten times slower on sorted input like FullLeaves.codes.
    occupied = [_unique_sorted(np.sort(full_codes))]
    for _ in range(depth):
        occupied.append(_unique_sorted(occupied[-1] >> BITS_PER_LEVEL))
    occupied.reverse()  # occupied[level]
    codes_per_level = []
    levels_per_level = []
    for level in range(1, depth + 1):
        candidates = children(occupied[level - 1]).ravel()  # sorted, as parents are sorted
        # The occupied nodes are a sorted subset of the candidates: mark them off by position.
        is_empty = np.ones(candidates.shape, dtype=bool)
        is_empty[np.searchsorted(candidates, occupied[level])] = False
        empty = candidates[is_empty]
        codes_per_level.append(empty)
        levels_per_level.append(np.full(empty.shape, level, dtype=np.int8))
    if not codes_per_level:
        return EmptyLeaves(codes=np.zeros(0, dtype=np.int64), levels=np.zeros(0, dtype=np.int8))
    return EmptyLeaves(codes=np.concatenate(codes_per_level), levels=np.concatenate(levels_per_level))


def _unique_sorted(sorted_codes: np.ndarray) -> np.ndarray:
    """Distinct values of an already sorted array (linear, unlike ``np.unique`` which sorts again)."""
    keep = np.empty(sorted_codes.shape, dtype=bool)
    keep[:1] = True
    np.not_equal(sorted_codes[1:], sorted_codes[:-1], out=keep[1:])
    return sorted_codes[keep]

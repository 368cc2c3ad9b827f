"""``np.unique`` of integer arrays by one plain sort, the same results several times faster.

numpy 2.4's ``np.unique`` hashes the values before it sorts the distinct ones, and with ``return_inverse``
it argsorts: measured on 10^6 int64 keys, 1.5 s and 0.6 s against 0.09 s for a plain sort and a linear pass.
The stages ask for the distinct columns, cells and labels of up to millions of leaves many times over.
"""

from __future__ import annotations

import numpy as np


def unique_ints(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)`` of an integer array: its distinct values, ascending.

    Parameters
    ----------
    values : (n,) integer array

    Returns
    -------
    (u,) array of the dtype of ``values``

    Examples
    --------
    >>> unique_ints(np.array([5, 1, 5, 3])).tolist()
    [1, 3, 5]
    """
    ordered = np.sort(np.asarray(values).ravel())
    return ordered[_run_starts(ordered)]


def unique_ints_counts(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(values, return_counts=True)`` of an integer array.

    Returns
    -------
    unique : (u,) array of the dtype of ``values``
        Distinct values, ascending.
    counts : (u,) int64 array
        How often each occurs.

    Examples
    --------
    >>> unique, counts = unique_ints_counts(np.array([5, 1, 5, 3]))
    >>> unique.tolist(), counts.tolist()
    ([1, 3, 5], [1, 1, 2])
    """
    ordered = np.sort(np.asarray(values).ravel())
    starts = np.flatnonzero(_run_starts(ordered))
    return ordered[starts], np.diff(starts, append=ordered.shape[0])


def unique_ints_inverse(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(values, return_inverse=True)`` of a 1D integer array.

    The value (less the minimum) and the position share one int64 key, so one sort of values replaces the
    argsort; a range too wide for that falls back to ``np.unique``.

    Parameters
    ----------
    values : (n,) integer array

    Returns
    -------
    unique : (u,) array of the dtype of ``values``
        Distinct values, ascending.
    inverse : (n,) int64 array
        ``unique[inverse] == values``.

    Examples
    --------
    >>> unique, inverse = unique_ints_inverse(np.array([7, -2, 7, 4]))
    >>> unique.tolist(), inverse.tolist()
    ([-2, 4, 7], [2, 0, 2, 1])
    """
    values = np.asarray(values)
    n = values.shape[0]
    if n == 0:
        return np.unique(values, return_inverse=True)
    low, high = int(values.min()), int(values.max())
    index_bits = max((n - 1).bit_length(), 1)
    if (high - low).bit_length() + index_bits > 63:
        return np.unique(values, return_inverse=True)
    packed = values.astype(np.int64) - low
    packed <<= index_bits
    packed |= np.arange(n, dtype=np.int64)
    packed.sort()
    order = packed & ((1 << index_bits) - 1)
    packed >>= index_bits
    first = _run_starts(packed)
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return (packed[first] + low).astype(values.dtype, copy=False), inverse


def _run_starts(ordered: np.ndarray) -> np.ndarray:
    """(n,) bool: where a run of equal values of the sorted ``ordered`` begins."""
    first = np.empty(ordered.shape, dtype=bool)
    first[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    return first


def column_bounds(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``values.min(axis=0), values.max(axis=0)`` of an (n, d) array, column by column.

    A reduction along axis 0 of a C-ordered (n, 3) array is several times slower than one per column.

    Parameters
    ----------
    values : (n, d) array, n >= 1

    Returns
    -------
    low, high : (d,) arrays of the dtype of ``values``

    Examples
    --------
    >>> low, high = column_bounds(np.array([[3, 1], [2, 5]]))
    >>> low.tolist(), high.tolist()
    ([2, 1], [3, 5])
    """
    columns = range(values.shape[1])
    low = np.array([values[:, c].min() for c in columns], dtype=values.dtype)
    high = np.array([values[:, c].max() for c in columns], dtype=values.dtype)
    return low, high

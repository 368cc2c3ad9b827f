"""Floor nodes: uniformly walkable cut leaves, and the rest of the standable cells covered by few squares.

The thesis splits a cut leaf that is not uniformly walkable into its quadrants (its Fig. 3.20). Near walls
that leaves most of a floor at leaf size: a quadrant's corners are fixed by the octree, a wall is not, so a
quadrant meets the wall, the door jamb or the clearance band it should have stopped at and is split again.
Here a cut leaf that is uniform stays one node; every other standable cell is covered by squares of any
integer side at any position, largest first (:func:`cover_squares`), each as uniform as a cut leaf must be.
A square is a node footprint like a cut leaf, so the graph's contract does not change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.config import GraphConfig

COVER_SIDES = (32, 24, 16, 12, 8, 6, 4, 3, 2)
"""Square sides tried after the cut leaves, largest first [cells]; what is left gets one node per cell."""

_BIG = np.float32(1e9)


@dataclass(frozen=True)
class FloorNodes:
    """Floor nodes of one layer: window-local squares with their footprint minima."""

    corner: np.ndarray
    """(n, 2) int64, window-local minimum cell."""
    size: np.ndarray
    """(n,) int64, edge [cells]."""
    clearance_m: np.ndarray
    """(n,) float32."""
    headroom_m: np.ndarray
    """(n,) float32."""


def _grown(window: np.ndarray, by: int, reduce: np.ufunc, fill: np.float32) -> np.ndarray:
    """Windows of side ``s`` (the value at ``[i, j]`` reduces the square with minimum cell ``[i, j]``) grown
    to side ``s + by`` for ``by <= s``: four windows of side ``s`` cover one of side ``s + by``. Beyond the
    raster counts as ``fill``."""
    along_x = np.empty_like(window)
    reduce(window[:-by], window[by:], out=along_x[:-by])
    reduce(window[-by:], fill, out=along_x[-by:])
    out = np.empty_like(window)
    reduce(along_x[:, :-by], along_x[:, by:], out=out[:, :-by])
    reduce(along_x[:, -by:], fill, out=out[:, -by:])
    return out


@dataclass(frozen=True)
class _Squares:
    """Per cell ``[i, j]``: the square of one side with that minimum cell."""

    uniform: np.ndarray
    """(nx, ny) bool, whole inside the raster and walkable evenly enough to be one node."""
    clearance_m: np.ndarray
    """(nx, ny) float32, minimum clearance over the square."""
    headroom_m: np.ndarray
    """(nx, ny) float32, minimum headroom over the square."""


class _Uniformity:
    """The node rule of :func:`floor_nodes` for squares of any side, from the windows of about half that
    side (cached)."""

    def __init__(
        self,
        standable: np.ndarray,
        clearance_m: np.ndarray,
        headroom_m: np.ndarray,
        passage: np.ndarray,
        cfg: GraphConfig,
    ) -> None:
        self.cfg = cfg
        # a cell that is not standable (and anything beyond the raster) spreads the headroom to 2 * _BIG,
        # so no square holding one is uniform; the reductions: min, max, min, max, max
        self._windows: dict[int, tuple[np.ndarray, ...]] = {
            1: (
                np.where(standable, clearance_m, _BIG).astype(np.float32),
                np.where(standable, clearance_m, -_BIG).astype(np.float32),
                np.where(standable, headroom_m, -_BIG).astype(np.float32),
                np.where(standable, headroom_m, _BIG).astype(np.float32),
                np.where(passage, clearance_m, -_BIG).astype(np.float32),
            )
        }
        self._squares: dict[int, _Squares] = {}

    def _window(self, side: int) -> tuple[np.ndarray, ...]:
        if side not in self._windows:
            half = (side + 1) // 2
            by = side - half
            self._windows[side] = tuple(
                _grown(w, by, op, fill)
                for w, op, fill in zip(
                    self._window(half),
                    (np.minimum, np.maximum, np.minimum, np.maximum, np.maximum),
                    (_BIG, -_BIG, -_BIG, _BIG, -_BIG),
                    strict=True,
                )
            )
        return self._windows[side]

    def squares(self, side: int) -> _Squares:
        if side not in self._squares:
            cfg = self.cfg
            c_lo, c_hi, h_lo, h_hi, in_passage = self._window(side)
            # a square holding a passage line keeps the line's full clearance (the widest actor that fits)
            spread_ok = (c_hi - c_lo <= cfg.clearance_tolerance_m) & (c_lo >= in_passage - 1e-4)
            uniform = (h_hi - h_lo <= cfg.headroom_tolerance_m) & ((c_lo >= cfg.clearance_cap_m) | spread_ok)
            # no actor fits anywhere in it: how uneven it is does not matter
            uniform |= (h_hi < _BIG / 2) & (h_lo > -_BIG / 2) & (c_hi < cfg.min_actor_half_width_m - 1e-6)
            self._squares[side] = _Squares(uniform, c_lo, h_lo)
        return self._squares[side]


def _cells(corner: np.ndarray, side: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays ((k, side, side) each) of the cells of the squares with minimum cells ``corner``."""
    ar = np.arange(side)
    return corner[:, 0, None, None] + ar[None, :, None], corner[:, 1, None, None] + ar[None, None, :]


_MARGIN = 2
"""Rows of taken cells round the raster in :func:`cover_squares`' padded mask (a sliver is one free cell
between a square and a taken cell)."""


def _leaves_no_sliver(taken: np.ndarray, corner: np.ndarray, side: int) -> np.ndarray:
    """(k,) bool, squares that would leave no one-cell sliver beside them: no free cell between the square
    and a taken cell (or the raster's edge) along any of its four sides."""
    ar = np.arange(side)
    i, j = corner[:, 0, None] + _MARGIN, corner[:, 1, None] + _MARGIN
    ok = np.ones(len(corner), bool)
    for near, far in (
        ((i - 1, j + ar), (i - 2, j + ar)),
        ((i + side, j + ar), (i + side + 1, j + ar)),
        ((i + ar, j - 1), (i + ar, j - 2)),
        ((i + ar, j + side), (i + ar, j + side + 1)),
    ):
        ok &= ~(~taken[near] & taken[far]).any(axis=1)
    return ok


def cover_squares(
    taken: np.ndarray, uniform: np.ndarray, side: int, *, step: int, avoid_slivers: bool
) -> np.ndarray:
    """Claim uniform ``side`` squares on free cells, lattice by lattice; updates ``taken`` in place.

    Squares of one lattice (minimum cells ``offset + side * [m, n]``) never overlap, so each lattice is one
    vectorised pass; lattices shifted by ``step`` cells in x and y follow, each taking what is still free.
    With ``avoid_slivers``, only squares that leave no one-cell sliver beside them are taken (a sliver
    becomes a row of single-cell nodes).

    Parameters
    ----------
    taken : (nx + 4, ny + 4) bool
        Cells already taken or not standable, with two rows of taken cells round the raster.
    uniform : (nx, ny) bool
        Whether the ``side`` square with minimum cell ``[i, j]`` may be one node.
    side, step : int
        Square side and lattice shift [cells], ``1 <= step <= side``.
    avoid_slivers : bool

    Returns
    -------
    (k, 2) int64
        Minimum cells of the squares claimed.
    """
    nx, ny = uniform.shape
    claimed = taken[_MARGIN:-_MARGIN, _MARGIN:-_MARGIN]
    found = [np.zeros((0, 2), np.int64)]
    for ox in range(0, side, step):
        for oy in range(0, side, step):
            lattice = (slice(ox, nx - side + 1, side), slice(oy, ny - side + 1, side))
            bi, bj = np.nonzero(uniform[lattice] & ~claimed[lattice])
            if not bi.size:
                continue
            corner = np.stack([ox + bi * side, oy + bj * side], axis=1).astype(np.int64)
            ii, jj = _cells(corner, side)
            free = ~claimed[ii, jj].any(axis=(1, 2))
            if avoid_slivers:
                free[free] = _leaves_no_sliver(taken, corner[free], side)
            claimed[ii[free], jj[free]] = True
            found.append(corner[free])
    return np.concatenate(found)


def floor_nodes(
    corner: np.ndarray,
    size: np.ndarray,
    standable: np.ndarray,
    clearance_m: np.ndarray,
    headroom_m: np.ndarray,
    passage: np.ndarray,
    cfg: GraphConfig,
) -> FloorNodes:
    """Nodes of one floor layer: its uniform cut leaves, then squares over the rest, then single cells.

    A node is *uniform* when all its cells are standable, its headroom spread is within
    ``headroom_tolerance_m`` and either its clearance is at least ``clearance_cap_m`` everywhere or it
    spreads by at most ``clearance_tolerance_m`` and nowhere drops below the clearance of the passage-line
    cells it holds: the middle line of a door or a gap keeps its full clearance (at leaf resolution where
    need be), so its full width is open to the widest actor that fits. A square no actor fits anywhere in
    (clearance below ``min_actor_half_width_m`` throughout) is uniform too. Every standable cell lies in
    exactly one node; a node's clearance and headroom are the minima over its footprint.

    Parameters
    ----------
    corner : (b, 2) int64 and size : (b,) int64
        Cut leaves (:func:`app.graph.cut.cut_blocks`), window-local.
    standable : (nx, ny) bool
    clearance_m, headroom_m : (nx, ny) float32
    passage : (nx, ny) bool
        Passage-line cells (:func:`app.graph.clearance.narrow_lines`).
    cfg : GraphConfig

    Returns
    -------
    FloorNodes

    Examples
    --------
    >>> free = np.ones((6, 6), bool)
    >>> nodes = floor_nodes(np.zeros((0, 2), np.int64), np.zeros(0, np.int64), free,
    ...                     np.full((6, 6), 1.0, np.float32), np.full((6, 6), 2.5, np.float32),
    ...                     np.zeros((6, 6), bool), GraphConfig())
    >>> nodes.size.tolist()   # one 6 x 6 square, not nine 2 x 2 quadrants
    [6]
    """
    rule = _Uniformity(standable, clearance_m, headroom_m, passage, cfg)
    taken = np.pad(~standable, _MARGIN, constant_values=True)
    claimed = taken[_MARGIN:-_MARGIN, _MARGIN:-_MARGIN]  # a view
    nx, ny = standable.shape
    parts: list[tuple[np.ndarray, int, _Squares]] = []
    # the cut leaves first (thesis 3.3.1): open space keeps the octree's large empty leaves
    for side in sorted(set(size.tolist()), reverse=True):
        if side < 2:
            continue
        squares = rule.squares(side)
        at = corner[size == side]
        at = at[(at[:, 0] + side <= nx) & (at[:, 1] + side <= ny)]
        at = at[squares.uniform[at[:, 0], at[:, 1]]]
        claimed[_cells(at, side)] = True
        parts.append((at, side, squares))
    # every side first where it leaves no sliver, then every side where it fits
    for avoid_slivers in (True, False):
        for side in COVER_SIDES:
            if side > min(nx, ny):
                continue
            squares = rule.squares(side)
            # big squares shifted by half their side find most positions; small ones try every shift
            step = side // 2 if side > 4 else 1
            at = cover_squares(taken, squares.uniform, side, step=step, avoid_slivers=avoid_slivers)
            parts.append((at, side, squares))
    single = np.argwhere(~claimed).astype(np.int64)
    parts.append((single, 1, rule.squares(1)))
    return FloorNodes(
        corner=np.concatenate([at for at, _, _ in parts]),
        size=np.concatenate([np.full(len(at), side, np.int64) for at, side, _ in parts]),
        clearance_m=np.concatenate([sq.clearance_m[at[:, 0], at[:, 1]] for at, _, sq in parts]).astype(
            np.float32
        ),
        headroom_m=np.concatenate([sq.headroom_m[at[:, 0], at[:, 1]] for at, _, sq in parts]).astype(
            np.float32
        ),
    )

"""Which xy columns of a storey are wall: full height, reaching the ceiling, in doors, pillars, and thin
objects fixed to a wall (the column half of :mod:`app.enrich.walls`, which finds and verifies the walls).

Columns are images over the storey's xy cells, in cells from the grid corner. A column is full height when
its leaves span the local clear height (floor to ceiling above it), judged with its 8 neighbours.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from app.config import WallConfig

GAP_CELLS = 2  # a sparse scan leaves at most this many cells of a floor or ceiling empty in a row
# a door's jamb lies up to two cells beyond the gap in the full-height cells (``full`` is widened by one)
JAMB_CELLS = 2
CONTACT_FILL = 0.5  # sparse scans leave a third of 5 cm cells empty, so half the band under the ceiling


def column_cover(local: np.ndarray, slab: np.ndarray, shape: tuple[int, int], k_floor: int,
                  height_cells: int, leaf_size_m: float, cfg: WallConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-height columns of one storey, and columns whose leaves reach the ceiling.

    ``local`` (p, 3) are the storey's candidate leaves and ``slab`` (q, 3) its floor and ceiling leaves, in
    cells from the grid corner; the storey's floor lies in cell row ``k_floor``. The clear height of a column
    runs from the floor to the ceiling above it (see :func:`_surface_height` for columns under a wall); a
    dropped ceiling lowers it. A column is judged together with its 8 neighbours, which absorb a noisy face
    spread over two columns and the empty cells of a sparse scan.

    Returns
    -------
    full : (shape) bool
        The leaves cover ``min_height_fraction`` of the clear height and touch the ceiling.
    reaches : (shape) bool
        The column has a leaf in the ``ceiling_contact_m`` under the ceiling and, with its neighbours, fills
        half of that band (touches the ceiling). A 2 m locker under a 2.2 m dropped ceiling does not; nor do
        stray leaves just under the ceiling.
    tall : (shape) bool
        The leaves cover ``min_height_fraction`` of the clear height, touching the ceiling or not.
    """
    if len(local) == 0:
        return np.zeros(shape, bool), np.zeros(shape, bool), np.zeros(shape, bool)
    reach = round(cfg.max_wall_thickness_m / leaf_size_m) // 2 + 2
    is_low = slab[:, 2] <= k_floor + height_cells // 2
    floor = _surface_height(shape, slab[is_low, :2], slab[is_low, 2], False, k_floor, reach)
    ceiling = _surface_height(shape, slab[~is_low, :2], slab[~is_low, 2], True, floor + height_cells + 1,
                              reach)
    low, high = floor[local[:, 0], local[:, 1]], ceiling[local[:, 0], local[:, 1]]
    inside = (local[:, 2] > low) & (local[:, 2] < high)  # not the slab edges of a stairwell, say
    k = local[inside, 2] - int(floor.min())
    covered = _neighbourhood_count(local[inside, 0], local[inside, 1], k, shape, int(k.max(initial=0)) + 1)
    contact_cells = max(1, round(cfg.ceiling_contact_m / leaf_size_m))
    depth = high - local[:, 2] - 1  # 0 = right under the ceiling
    near = (depth >= 0) & (depth < contact_cells)
    # a wider neighbourhood here: the band is only a few cells high, and sparse scans leave it patchy
    i, j = local[near, 0], local[near, 1]
    contact = _neighbourhood_count(i, j, depth[near], shape, contact_cells, radius=2)
    own = np.bincount(i * shape[1] + j, minlength=shape[0] * shape[1]).reshape(shape)
    # ... but the column or one of its 8 neighbours must touch the ceiling itself: the side panel of a
    # locker two cells from a wall borrows the wall's contact otherwise (under a dropped ceiling a 2 m locker
    # is also full height)
    self_contact = ndimage.binary_dilation(own > 0, np.ones((3, 3), bool))
    touches = (contact >= CONTACT_FILL * contact_cells) & self_contact
    tall = covered >= cfg.min_height_fraction * (ceiling - floor - 1)
    return touches & tall, touches & (own > 0), tall


def _neighbourhood_count(i: np.ndarray, j: np.ndarray, k: np.ndarray, shape: tuple[int, int], k_size: int,
                         radius: int = 1) -> np.ndarray:
    """(shape) int64: distinct heights ``k`` (0 .. k_size-1) among the leaves of the columns within ``radius``
    (Chebyshev) of each column.

    Heights are bits of one packed byte column per (i, j), so the union over neighbours is a bitwise or.
    """
    n_bytes = k_size // 8 + 1
    # cells are unique, so no two leaves set the same bit and a sum of bit values is their bitwise or
    packed = np.bincount((i * shape[1] + j) * n_bytes + (k >> 3), weights=np.left_shift(1, k & 7),
                         minlength=shape[0] * shape[1] * n_bytes).astype(np.uint8).reshape(shape + (n_bytes,))
    padded = np.pad(packed, ((radius, radius), (radius, radius), (0, 0)))
    union = np.zeros_like(packed)
    for di in range(2 * radius + 1):
        for dj in range(2 * radius + 1):
            union |= padded[di:di + shape[0], dj:dj + shape[1]]
    return np.bitwise_count(union).sum(axis=2, dtype=np.int64)


def _surface_height(shape: tuple[int, int], ij: np.ndarray, k: np.ndarray, lowest: bool,
                    default: np.ndarray | int, reach_cells: int) -> np.ndarray:
    """(shape) int64: lowest (or highest) ``k`` per column; a column without leaves takes the lowest (highest)
    value within ``reach_cells``, then ``default``.

    Wall columns have no floor or ceiling leaves of their own; their room's surface lies within a few cells.
    Of two rooms at different heights the lower ceiling (higher floor) is the cautious one for both faces.
    The gaps of a sparse scan inside a room are filled from within ``GAP_CELLS`` first, so that a column
    next to a wall keeps its own room's ceiling rather than the dropped ceiling of the room behind the wall
    (under which a locker against the wall would reach the ceiling).
    """
    sentinel = 2**30 if lowest else -(2**30)  # scipy's extreme filters mangle the int64 extremes
    image = np.full(shape, sentinel, dtype=np.int64)
    (np.minimum if lowest else np.maximum).at(image, (ij[:, 0], ij[:, 1]), k)
    extreme = ndimage.minimum_filter if lowest else ndimage.maximum_filter
    for cells in (min(GAP_CELLS, reach_cells), reach_cells):
        image = np.where(image == sentinel, extreme(image, size=2 * cells + 1), image)
    return np.where(image == sentinel, default, image)


def mark_wall(wall_columns: np.ndarray, columns: tuple[np.ndarray, ...],
               axis: int, core: tuple[int, int], band_cells: int, along: np.ndarray,
               opening_cells: int) -> None:
    """Mark the columns of one verified wall in ``wall_columns`` (in place).

    ``columns`` are the storey's (shape) bool images ``full``, ``reaches``, ``tall`` (see
    :func:`column_cover`),
    ``occupied`` (the column holds a leaf still to classify) and ``floor_columns`` (it holds a floor leaf).
    ``core`` [first, stop) are the rows of the wall's faces and the space between them, ``band_cells`` more
    on either side take noisy faces. A cell along the wall is wall where the band is full height, or where
    it lies in a gap of at most ``opening_cells`` between full-height cells and reaches the ceiling (a lintel
    over a door, the wall above a cupboard). There, core columns that are full height or reach the ceiling
    are wall, margin columns only when they reach the ceiling themselves: the side of a cupboard standing
    against the wall does not. A door is a gap with floor between the faces (a cupboard stands on the floor
    and hides it): there and at its jambs every occupied core column is wall, since the lintel underside and
    the jamb faces are all that lies between the faces of a wall. In such a gap, core columns that are tall
    but stop short of the ceiling are wall too: the wall behind the top of a stair flight is hidden by the
    flight over its last metre, and a stretch of wall between full-height wall is the same wall.
    """
    full, reaches, tall, occupied, floor_columns = columns
    first, stop = max(core[0] - band_cells, 0), core[1] + band_cells
    band_full = (full[first:stop] if axis == 0 else full[:, first:stop].T).any(axis=0)
    band_reaches = (reaches[first:stop] if axis == 0 else reaches[:, first:stop].T).any(axis=0)
    index = np.arange(along.shape[0])
    before = np.maximum.accumulate(np.where(band_full, index, -len(index)))
    after = np.minimum.accumulate(np.where(band_full, index, 2 * len(index))[::-1])[::-1]
    lintel = ~band_full & band_reaches & (after - before - 1 <= opening_cells)
    wall = (band_full | lintel) & along
    section = (slice(first, stop), wall) if axis == 0 else (wall, slice(first, stop))
    wall_columns[section] |= reaches[section]
    section = (slice(*core), wall) if axis == 0 else (wall, slice(*core))
    wall_columns[section] |= full[section]
    # the wall's top hidden behind the top of a stair flight: tall core columns in a short gap between
    # full-height stretches (not along them, where a tall locker's side may pair with the wall's face)
    hidden = ~band_full & (after - before - 1 <= opening_cells) & along
    section = (slice(*core), hidden) if axis == 0 else (hidden, slice(*core))
    wall_columns[section] |= tall[section]
    # a few columns of a face that a sparse scan or an occluding baluster left short, between wall columns
    core_view = wall_columns[slice(*core)] if axis == 0 else wall_columns[:, slice(*core)].T
    core_occupied = occupied[slice(*core)] if axis == 0 else occupied[:, slice(*core)].T
    core_view |= ndimage.binary_closing(core_view, structure=np.ones((1, 5), bool)) & core_occupied & along
    # and what lies between the two faces along full-height stretches (noise off a jamb's face, say), not in
    # a door, where a doorstop stands between the jambs
    below = np.logical_or.accumulate(core_view, axis=0)
    between = below & np.logical_or.accumulate(core_view[::-1], axis=0)[::-1]
    core_view |= between & core_occupied & band_full
    # not along full-height stretches, where the "two faces" may be a wall and a cupboard front against it
    core_floor = floor_columns[slice(*core)] if axis == 0 else floor_columns[:, slice(*core)].T
    floor_between = core_floor.any(axis=0)
    opening = ndimage.binary_dilation(lintel & along & floor_between, iterations=JAMB_CELLS)
    section = (slice(*core), opening) if axis == 0 else (opening, slice(*core))
    wall_columns[section] |= occupied[section]


def pillar_columns(full: np.ndarray, leaf_size_m: float, cfg: WallConfig) -> np.ndarray:
    """(shape) bool: connected full-height columns whose footprint fits in ``max_pillar_side_m`` squared."""
    labels, _ = ndimage.label(full, structure=np.ones((3, 3), bool))
    boxes = ndimage.find_objects(labels)
    # the neighbour union in column_cover widens a footprint by one column on each side
    limit = cfg.max_pillar_side_m / leaf_size_m + 2
    small = [b is not None and max(b[0].stop - b[0].start, b[1].stop - b[1].start) <= limit for b in boxes]
    return np.array([False, *small], dtype=bool)[labels]


def thin_attachments(wall: np.ndarray, other: np.ndarray, axis: int) -> np.ndarray:
    """(p,) bool: leaves of wall columns that belong to a thin object fixed to the wall's face.

    ``wall`` (p, 3) are the leaves of the columns of walls across ``axis`` (0: walls x = const), ``other``
    (q, 3) the storey's leaves outside wall columns, both in non-negative cells. A handrail or a balustrade
    mounted flush on a wall is about one leaf deep: its room side lies in the next column, where nothing lies
    behind it (one more leaf into the room), and it runs on along the wall or up to the next post (it has
    another leaf of its own). Where it crosses the wall's
    column it hides the wall, so the wall-column leaf beside such a room-side leaf is the object's, not the
    wall's. A cupboard or a table top touching a wall goes deeper into the room and is not thin; a stray
    noisy leaf beside a face has no neighbour of its own.

    Examples
    --------
    >>> wall = np.array([[0, 0, k] for k in range(6)])
    >>> rail = np.array([[0, 1, 3], [1, 1, 3], [1, 0, 3]])
    >>> thin_attachments(wall, rail, 1).tolist()
    [False, False, False, True, False, False]
    """
    attached = np.zeros(len(wall), dtype=bool)
    if len(wall) == 0 or len(other) == 0:
        return attached
    # padded by one cell on every side so that neighbour keys never wrap
    size = np.maximum(wall.max(axis=0), other.max(axis=0)) + 3
    # only columns next to a wall column across ``axis`` can hold an attachment: keep the leaves within two
    # columns of those, so the key sets stay small
    wall_image, other_image = np.zeros((2, size[0], size[1]), dtype=bool)
    wall_image[wall[:, 0] + 1, wall[:, 1] + 1] = True
    other_image[other[:, 0] + 1, other[:, 1] + 1] = True
    beside_wall = other_image & (np.roll(wall_image, 1, axis=axis) | np.roll(wall_image, -1, axis=axis))
    zone = ndimage.binary_dilation(beside_wall, np.ones((5, 5), bool))
    wall_in, other_in = zone[wall[:, 0] + 1, wall[:, 1] + 1], zone[other[:, 0] + 1, other[:, 1] + 1]
    near_wall, near_other = wall[wall_in], other[other_in]
    if len(near_wall) == 0 or len(near_other) == 0:
        return attached

    def key(c: np.ndarray) -> np.ndarray:
        return ((c[:, 0] + 1) * size[1] + c[:, 1] + 1) * size[2] + c[:, 2] + 1

    def present(c: np.ndarray, keys: np.ndarray) -> np.ndarray:
        k = key(c)
        return keys[np.minimum(np.searchsorted(keys, k), len(keys) - 1)] == k

    # sorted by key, the shifted queries come sorted too, which searchsorted answers much faster
    other_keys = key(near_other)
    order_other, order_wall = np.argsort(other_keys), np.argsort(key(near_wall))
    near_other, other_keys = near_other[order_other], other_keys[order_other]
    near_wall = near_wall[order_wall]
    all_keys = np.sort(np.concatenate([other_keys, key(near_wall)]))
    steps = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    own_neighbours = sum(present(near_other + d, other_keys).astype(np.int8) for d in steps)
    linked_keys = np.sort(key(near_other[own_neighbours >= 1]))
    if len(linked_keys) == 0:
        return attached
    found = np.zeros(len(near_wall), dtype=bool)
    for d in steps[2 * axis:2 * axis + 2]:
        beside = near_wall + d
        found |= present(beside, linked_keys) & ~present(beside + d, all_keys)
    attached[np.flatnonzero(wall_in)[order_wall]] = found
    return attached

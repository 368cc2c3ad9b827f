"""Final leaf classes: every occupied leaf that no stage claimed is an obstacle (thesis 3.2: "all not
classified points will therefore be obstacles").

Precedence where masks overlap (the stages normally hand each other only unclaimed leaves, so overlaps are
rare): stair > floor > ceiling > wall > obstacle. Stair wins over floor because a flight's lowest and highest
treads and intermediate landings lie at floor height and the stair stage looks at them in more detail; floor
and ceiling win over wall because the wall stage never sees them. A leaf outside every storey that no stage
claimed is :attr:`LeafClass.UNCLASSIFIED` (for example points above the roof or below the lowest floor): no
storey, no decision.
"""

from __future__ import annotations

import numpy as np

from app.constants import NO_STOREY, LeafClass

#: (class, mask name) from the lowest to the highest precedence; later entries overwrite earlier ones
PRECEDENCE: tuple[tuple[LeafClass, str], ...] = (
    (LeafClass.WALL, "is_wall"),
    (LeafClass.CEILING, "is_ceiling"),
    (LeafClass.FLOOR, "is_floor"),
    (LeafClass.STAIR, "is_stair"),
)


def assign_classes(n: int, *, is_floor: np.ndarray, is_ceiling: np.ndarray, is_wall: np.ndarray,
                   is_stair: np.ndarray, leaf_storey: np.ndarray | None = None) -> np.ndarray:
    """LAS class code of every full leaf.

    Parameters
    ----------
    n : int
        Number of full leaves.
    is_floor, is_ceiling, is_wall, is_stair : (n,) bool
        Leaves claimed by the storey, wall and stair stages.
    leaf_storey : (n,) int16, optional
        Storey number of each leaf (``NO_STOREY`` = -1 for none). When given, unclaimed leaves outside every
        storey are unclassified instead of obstacles.

    Returns
    -------
    (n,) uint8
        :class:`app.constants.LeafClass` codes, see the module docstring for the precedence.

    Raises
    ------
    ValueError
        If a mask does not have shape ``(n,)``.

    Examples
    --------
    >>> f = np.array([True, False, False, False])
    >>> w = np.array([False, True, False, False])
    >>> s = np.array([True, False, False, False])
    >>> none = np.zeros(4, bool)
    >>> assign_classes(4, is_floor=f, is_ceiling=none, is_wall=w, is_stair=s,
    ...                leaf_storey=np.array([0, 0, 0, -1], np.int16)).tolist()
    [67, 66, 68, 1]
    """
    masks = {"is_floor": is_floor, "is_ceiling": is_ceiling, "is_wall": is_wall, "is_stair": is_stair}
    if leaf_storey is not None:
        masks["leaf_storey"] = leaf_storey
    for name, mask in masks.items():
        if np.shape(mask) != (n,):
            raise ValueError(f"assign_classes: {name} must have shape ({n},), got {np.shape(mask)}")
    classes = np.full(n, LeafClass.OBSTACLE, dtype=np.uint8)
    if leaf_storey is not None:
        classes[leaf_storey == NO_STOREY] = LeafClass.UNCLASSIFIED
    for code, name in PRECEDENCE:
        classes[masks[name]] = code
    return classes


def slab_structure(ijk: np.ndarray, in_slab: np.ndarray, is_surface: np.ndarray, *, slab_cells: int
                   ) -> np.ndarray:
    """Slab leaves that belong to the slab: a floor or ceiling leaf lies in their own column nearby.

    The leaves between a ceiling and the floor above it are slab structure (the edge round a stairwell, the
    slab's faces), except inside the stairwell hole, where the handrails of the flight and the posts of the
    balustrade pass through the slab's height with no slab above or below them.

    Parameters
    ----------
    ijk : (n, 3) int
        Deepest-level cells of the full leaves.
    in_slab : (n,) bool
        Leaves inside the height of a slab (:func:`app.enrich.storeys.slab_leaves`).
    is_surface : (n,) bool
        Floor and ceiling leaves.
    slab_cells : int
        Largest slab thickness in leaves: the floor above or the ceiling below lies this close.

    Returns
    -------
    (n,) bool
        The ``in_slab`` leaves with a surface leaf at most ``slab_cells`` rows above or below in their column.

    Raises
    ------
    ValueError
        If the array shapes disagree.

    Examples
    --------
    >>> ijk = np.array([[0, 0, 10], [0, 0, 12], [1, 0, 11], [1, 0, 0]])
    >>> slab_structure(ijk, np.array([True, False, True, False]), np.array([False, True, False, True]),
    ...                slab_cells=4).tolist()
    [True, False, False, False]
    """
    n = ijk.shape[0]
    if ijk.shape != (n, 3) or not in_slab.shape == is_surface.shape == (n,):
        raise ValueError(f"slab_structure needs ijk (n, 3) and (n,) masks; got {ijk.shape}, {in_slab.shape}, "
                         f"{is_surface.shape}")
    keep = np.zeros(n, dtype=bool)
    if not in_slab.any() or not is_surface.any():
        return keep
    cells = ijk.astype(np.int64) - [ijk[:, axis].min() for axis in range(3)]
    rows = int(cells[:, 2].max()) + 2 * slab_cells + 2
    # one key per leaf, column-major then height: neighbours in a column are neighbours in the sorted keys
    key = ((cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]) * rows + cells[:, 2] + slab_cells + 1)
    surface = np.sort(key[is_surface])
    query = key[in_slab]
    above = surface[np.minimum(np.searchsorted(surface, query), len(surface) - 1)]
    below = surface[np.maximum(np.searchsorted(surface, query) - 1, 0)]
    near = (np.abs(above - query) <= slab_cells) | (np.abs(query - below) <= slab_cells)
    keep[in_slab] = near
    return keep

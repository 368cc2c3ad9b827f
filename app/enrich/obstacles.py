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


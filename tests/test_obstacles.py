"""Final class codes and their precedence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.constants import NO_STOREY, LeafClass
from app.enrich.obstacles import PRECEDENCE, assign_classes

MASKS = ("is_floor", "is_ceiling", "is_wall", "is_stair")
CODE = {"is_floor": LeafClass.FLOOR, "is_ceiling": LeafClass.CEILING, "is_wall": LeafClass.WALL,
        "is_stair": LeafClass.STAIR}


def test_unclaimed_leaves_are_obstacles_and_claims_keep_their_class():
    n = 5
    masks = {name: np.zeros(n, bool) for name in MASKS}
    for i, name in enumerate(MASKS):
        masks[name][i] = True
    classes = assign_classes(n, **masks)
    assert classes.dtype == np.uint8
    assert classes.tolist() == [64, 65, 66, 67, 68]


def test_outside_every_storey_is_unclassified_unless_claimed():
    masks = {name: np.zeros(3, bool) for name in MASKS}
    masks["is_wall"][1] = True
    storey = np.array([NO_STOREY, NO_STOREY, 0], np.int16)
    assert assign_classes(3, leaf_storey=storey, **masks).tolist() == [1, 66, 68]


@given(st.lists(st.tuples(*(st.booleans() for _ in MASKS)), min_size=1, max_size=50))
def test_precedence_matches_a_naive_reference(rows):
    n = len(rows)
    masks = {name: np.array([r[i] for r in rows], bool) for i, name in enumerate(MASKS)}
    order = [name for _, name in PRECEDENCE][::-1]  # highest first
    expected = [next((int(CODE[name]) for name in order if masks[name][i]), int(LeafClass.OBSTACLE))
                for i in range(n)]
    assert assign_classes(n, **masks).tolist() == expected
    assert order[0] == "is_stair" and order[-1] == "is_wall"


def test_mask_of_wrong_length_raises():
    masks = {name: np.zeros(3, bool) for name in MASKS}
    masks["is_stair"] = np.zeros(2, bool)
    with pytest.raises(ValueError, match="is_stair"):
        assign_classes(3, **masks)

"""The body the scanner's carrier swept along the trajectory is free space (app.enrich.walked)."""

from __future__ import annotations

import networkx as nx
import numpy as np
from graph_scenes import LEAF_M, scene
from test_graph_build import CFG, nearest_node, usable

from app.config import StoreyConfig, WalkedConfig
from app.constants import LeafClass
from app.enrich.storeys import Storey
from app.enrich.walked import swept_leaves
from app.graph.build import build_graph

HEAD_M = 1.5
STOREY = Storey(number=0, floor_z_m=0.0, ceiling_z_m=2.6, landing=False, area_m2=10.0)
# along y = 1 m, a position every 0.1 m (10 Hz at a walking pace)
WALK = np.column_stack([np.linspace(0.3, 4.7, 45), np.full(45, 1.0), np.full(45, HEAD_M)])


def _corridor_with_a_ghost():
    """A 2 m wide corridor along x, a person standing on the walked line, a cupboard against the wall."""
    return [
        ((0, 0, -0.05), (5, 2, 0.0), LeafClass.FLOOR),
        ((0, 0, 2.6), (5, 2, 2.65), LeafClass.CEILING),
        ((0, -0.1, 0.0), (5, 0.0, 2.6), LeafClass.WALL),
        ((0, 2.0, 0.0), (5, 2.1, 2.6), LeafClass.WALL),
        ((2.3, 0.8, 0.05), (2.7, 1.2, 1.9), LeafClass.OBSTACLE),  # the ghost: a tall person on the line
        ((1.0, 1.55, 0.0), (1.6, 2.0, 1.9), LeafClass.OBSTACLE),  # a cupboard 0.55 m off the line
        ((3.5, 0.0, 2.1), (4.0, 2.0, 2.2), LeafClass.OBSTACLE),  # a beam above the head
    ]


def _swept(octree, cfg=None, walk=WALK):
    limits = StoreyConfig()
    return swept_leaves(
        octree.full, walk, [STOREY], frame=octree.frame, min_height_m=limits.trajectory_height_min_m,
        max_height_m=limits.trajectory_height_max_m, cfg=cfg or WalkedConfig(),
    )


def _centroids(octree):
    return octree.frame.origin + octree.full.sum_xyz / octree.full.counts[:, None]


def test_the_ghost_on_the_walked_line_is_swept_and_nothing_else():
    octree, leaf_class = scene(_corridor_with_a_ghost(), depth=7)
    swept = _swept(octree)
    c = _centroids(octree)
    near = (np.abs(c[:, 0] - 2.5) < 0.25) & (np.abs(c[:, 1] - 1.0) < 0.25)
    ghost = near & (c[:, 2] > 0.1) & (c[:, 2] < 1.6)
    assert ghost.any() and swept[ghost].all()
    # the floor under the walker, the walls, the cupboard beside the line and the beam above the head stay
    assert not swept[leaf_class == LeafClass.FLOOR].any()
    assert not swept[leaf_class == LeafClass.WALL].any()
    assert not swept[(c[:, 0] < 1.7) & (c[:, 1] > 1.5)].any()
    assert not swept[c[:, 2] > 2.0].any()
    # above the carrier's own height nothing is swept
    assert not swept[c[:, 2] > WalkedConfig().carrier_height_m + LEAF_M].any()


def test_without_a_trajectory_or_disabled_nothing_is_swept():
    octree, _ = scene(_corridor_with_a_ghost(), depth=7)
    none = _swept(octree, walk=None)
    assert not none.any()
    assert not _swept(octree, WalkedConfig(enabled=False)).any()


def test_the_graph_passes_where_the_walker_went():
    octree, leaf_class = scene(_corridor_with_a_ghost() + [
        # a wall across the corridor with a 0.8 m door on the walked line; a ghost stands in the door
        ((3.0, 0.0, 0.0), (3.1, 0.6, 2.6), LeafClass.WALL),
        ((3.0, 1.4, 0.0), (3.1, 2.0, 2.6), LeafClass.WALL),
        ((2.9, 0.85, 0.05), (3.2, 1.15, 1.75), LeafClass.OBSTACLE),
    ], depth=7)
    swept = _swept(octree)
    start, goal = (0.6, 1.0), (4.5, 1.0)
    blocked = build_graph(octree, leaf_class, [STOREY], cfg=CFG)
    person = usable(blocked, width_m=0.5, height_m=1.8, max_step_m=0.21)
    a, b = nearest_node(blocked, *start, 0), nearest_node(blocked, *goal, 0)
    assert not (person.has_node(a) and person.has_node(b) and nx.has_path(person, a, b))
    walked = build_graph(octree, leaf_class, [STOREY], cfg=CFG, transient=swept)
    person = usable(walked, width_m=0.5, height_m=1.8, max_step_m=0.21)
    a, b = nearest_node(walked, *start, 0), nearest_node(walked, *goal, 0)
    assert nx.has_path(person, a, b)


def test_treads_the_walker_climbs_are_not_swept():
    """At the foot of a stair the head is still within carrying height of the storey floor: the body band
    reaches down to that floor, yet the treads it climbs face up and stay."""
    treads = [((2.0 + 0.28 * k, 0.5, 0.0), (2.28 + 0.28 * k, 1.5, 0.18 * (k + 1)), LeafClass.STAIR)
              for k in range(5)]
    octree, leaf_class = scene([((0, 0, -0.05), (5, 2, 0.0), LeafClass.FLOOR), *treads], depth=7)
    climb = np.column_stack([np.linspace(0.3, 3.3, 31), np.full(31, 1.0), np.zeros(31)])
    climb[:, 2] = HEAD_M + np.clip((climb[:, 0] - 2.0) / 0.28, 0, None) * 0.18 * 0.9
    c = _centroids(octree)
    up = np.zeros(len(c), dtype=bool)  # the tops of the treads face up (the normals stage's horizontal)
    for lo, hi, _ in treads:
        up |= (np.abs(c[:, 2] - hi[2]) < LEAF_M) & (c[:, 0] >= lo[0]) & (c[:, 0] <= hi[0])
    limits = StoreyConfig()
    kwargs = {"min_height_m": limits.trajectory_height_min_m, "max_height_m": limits.trajectory_height_max_m,
              "cfg": WalkedConfig()}
    careless = swept_leaves(octree.full, climb, [STOREY], frame=octree.frame, **kwargs)
    assert careless[up].any()  # without knowing which surfaces face up, the first treads would go
    swept = swept_leaves(octree.full, climb, [STOREY], frame=octree.frame, standable=up, **kwargs)
    assert not swept[up].any()

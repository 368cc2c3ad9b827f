"""The layer of a staircase the stair stage measured cell by cell (``StairFlight.surface_z_m``)."""

from __future__ import annotations

import dataclasses
import math

import networkx as nx
import numpy as np
from graph_scenes import FLIGHT_START_M, RISER_M, RISERS, STOREY_M, TREAD_M, stair_scene
from test_graph_build import CFG, nearest_node, usable

from app.graph.build import build_graph


def _measured(flight, octree, holes: bool = False) -> np.ndarray:
    """Tread height over every cell of the flight's footprint (what the stair stage reports)."""
    frame = octree.frame
    x0, y0, x1, y1 = flight.footprint_m
    i = np.arange(math.ceil((x0 - frame.origin[0]) / frame.leaf_size_m - 0.5),
                  math.floor((x1 - frame.origin[0]) / frame.leaf_size_m - 0.5) + 1)
    j = np.arange(math.ceil((y0 - frame.origin[1]) / frame.leaf_size_m - 0.5),
                  math.floor((y1 - frame.origin[1]) / frame.leaf_size_m - 0.5) + 1)
    x = frame.origin[0] + (i + 0.5) * frame.leaf_size_m
    step = np.clip(np.floor((x - FLIGHT_START_M) / TREAD_M) + 1, 1, RISERS - 1)
    grid = np.repeat((step * RISER_M)[:, None], j.size, axis=1).astype(np.float32)
    if holes:  # a sparse scan: every other cell of the surface unseen
        grid[::2, 1::2] = np.nan
        grid[1::2, ::2] = np.nan
    return grid


def test_measured_staircase_joins_the_storeys():
    octree, leaf_class, storeys, flight = stair_scene("+x")
    measured = dataclasses.replace(flight, direction="+y", surface_z_m=_measured(flight, octree, holes=True))
    # the measured surface, not the (here wrong) axis of ascent, places the nodes
    graph = build_graph(octree, leaf_class, storeys, [measured], cfg=CFG)
    person = usable(graph, width_m=0.5, height_m=1.8, max_step_m=0.21)
    bottom = nearest_node(graph, 0.4, 1.0, 0)
    top = nearest_node(graph, 6.0, 1.0, 1)
    assert graph.node_xyz[top, 2] == np.float32(STOREY_M)
    path = nx.shortest_path(person, bottom, top)
    steps = np.abs(np.diff(graph.node_xyz[path, 2]))
    assert steps.max() <= 0.21 and graph.node_kind[path].max() == 1
    wheelchair = usable(graph, width_m=0.9, height_m=1.5, max_step_m=0.03, stairs=False)
    assert not (
        wheelchair.has_node(bottom) and wheelchair.has_node(top) and nx.has_path(wheelchair, bottom, top)
    )


def test_without_a_measured_surface_the_flight_is_straight():
    octree, leaf_class, storeys, flight = stair_scene("+x")
    assert flight.surface_z_m is None
    empty = dataclasses.replace(flight, surface_z_m=np.full((3, 3), np.nan, dtype=np.float32))
    straight = build_graph(octree, leaf_class, storeys, [flight], cfg=CFG)
    unmeasured = build_graph(octree, leaf_class, storeys, [empty], cfg=CFG)
    assert straight.n_nodes == unmeasured.n_nodes

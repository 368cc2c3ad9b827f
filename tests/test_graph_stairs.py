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


def _flight_beside_a_wall(*, wall: bool, unseen_m: float):
    """The straight flight of ``stair_scene("+x")`` with the ``unseen_m`` of its treads next to y0 unscanned
    (a hand-held scanner's shadow) and, with ``wall``, a wall along that side."""
    from graph_scenes import FLIGHT_ACROSS_M, FLIGHT_START_M, SIDE_M, WIDTH_M, scene

    from app.constants import LeafClass
    from app.enrich.storeys import Storey

    y0, y1 = FLIGHT_ACROSS_M
    run_end = FLIGHT_START_M + (RISERS - 1) * TREAD_M
    boxes = [((0, 0, -0.05), (SIDE_M, WIDTH_M, 0), LeafClass.FLOOR),
             ((run_end, 0, STOREY_M - 0.05), (SIDE_M, WIDTH_M, STOREY_M), LeafClass.FLOOR)]
    for step in range(1, RISERS):
        x = FLIGHT_START_M + (step - 1) * TREAD_M
        boxes.append(((x, y0 + unseen_m, 0), (x + TREAD_M, y1, step * RISER_M), LeafClass.STAIR))
    if wall:
        boxes.append(((FLIGHT_START_M, y0 - 0.1, 0), (run_end, y0, STOREY_M + 0.5), LeafClass.WALL))
    octree, leaf_class = scene(boxes)
    _, _, _, flight = stair_scene("+x")
    measured = _measured(flight, octree)
    frame = octree.frame
    y = frame.origin[1] + (np.arange(measured.shape[1]) + np.ceil((y0 - frame.origin[1]) / frame.leaf_size_m
                                                                  - 0.5) + 0.5) * frame.leaf_size_m
    measured[:, y < y0 + unseen_m] = np.nan  # the stair stage measures only what the scan saw
    storeys = [Storey(0, 0.0, 2.7, False, 10.0), Storey(1, STOREY_M, STOREY_M + 2.7, False, 10.0)]
    measured_flight = dataclasses.replace(flight, surface_z_m=measured)
    return build_graph(octree, leaf_class, storeys, [measured_flight], cfg=CFG)


def test_an_unseen_strip_between_a_flight_and_its_wall_is_tread():
    # a 1 m flight of which the 0.5 m along its wall holds no point: its treads run to the wall, so a
    # firefighter (0.8 m) climbs it; with the side open (no wall) nothing says the treads go on, and the
    # 0.5 m seen is all the flight there is
    for wall, climbs in ((True, True), (False, False)):
        graph = _flight_beside_a_wall(wall=wall, unseen_m=0.5)
        firefighter = usable(graph, width_m=0.8, height_m=2.0, max_step_m=0.21)
        bottom, top = nearest_node(graph, 0.4, 1.0, 0), nearest_node(graph, 5.75, 1.0, 1)
        assert (firefighter.has_node(bottom) and firefighter.has_node(top)
                and nx.has_path(firefighter, bottom, top)) == climbs, f"wall={wall}"


def _flight_with_unseen_treads(*, unseen_steps: range, walls: bool, floor_under: bool = True,
                               obstacle: bool = False):
    """The straight flight of ``stair_scene("+x")`` with the treads ``unseen_steps`` holding no point and
    not measured by the stair stage; with ``walls``, walls along both of its sides; without
    ``floor_under``, no floor is seen under the flight (its treads hide it); with ``obstacle``, a box stands
    where the unseen treads would be."""
    from graph_scenes import FLIGHT_ACROSS_M, FLIGHT_START_M, SIDE_M, WIDTH_M, scene

    from app.constants import LeafClass

    y0, y1 = FLIGHT_ACROSS_M
    run_end = FLIGHT_START_M + (RISERS - 1) * TREAD_M
    first_x = FLIGHT_START_M + (min(unseen_steps) - 1) * TREAD_M
    last_x = FLIGHT_START_M + max(unseen_steps) * TREAD_M
    boxes = [((run_end, 0, STOREY_M - 0.05), (SIDE_M, WIDTH_M, STOREY_M), LeafClass.FLOOR)]
    if floor_under:
        boxes.append(((0, 0, -0.05), (SIDE_M, WIDTH_M, 0), LeafClass.FLOOR))
    else:
        boxes += [((0, 0, -0.05), (first_x, WIDTH_M, 0), LeafClass.FLOOR),
                  ((last_x, 0, -0.05), (SIDE_M, WIDTH_M, 0), LeafClass.FLOOR)]
    for step in range(1, RISERS):
        if step not in unseen_steps:
            x = FLIGHT_START_M + (step - 1) * TREAD_M
            boxes.append(((x, y0, 0), (x + TREAD_M, y1, step * RISER_M), LeafClass.STAIR))
    if walls:
        boxes += [((FLIGHT_START_M, y0 - 0.1, 0), (run_end, y0, STOREY_M + 0.5), LeafClass.WALL),
                  ((FLIGHT_START_M, y1, 0), (run_end, y1 + 0.1, STOREY_M + 0.5), LeafClass.WALL)]
    if obstacle:
        boxes.append(((first_x, y0 + 0.3, 0.3), (last_x, y1 - 0.3, 1.5), LeafClass.OBSTACLE))
    octree, leaf_class = scene(boxes)
    _, _, storeys, flight = stair_scene("+x")
    measured = _measured(flight, octree)
    frame = octree.frame
    first_cell = np.ceil((FLIGHT_START_M - frame.origin[0]) / frame.leaf_size_m - 0.5)
    x = frame.origin[0] + (np.arange(measured.shape[0]) + first_cell + 0.5) * frame.leaf_size_m
    # the stair stage measures only what the scan saw: not the cells wholly within the unseen treads
    half = frame.leaf_size_m / 2
    measured[(x - half >= first_x - 1e-9) & (x + half <= last_x + 1e-9), :] = np.nan
    measured_flight = dataclasses.replace(flight, surface_z_m=measured)
    return build_graph(octree, leaf_class, storeys, [measured_flight], cfg=CFG)


def _person_climbs(graph) -> bool:
    person = usable(graph, width_m=0.5, height_m=1.8, max_step_m=0.21)
    bottom, top = nearest_node(graph, 0.4, 1.0, 0), nearest_node(graph, 5.75, 1.0, 1)
    return person.has_node(bottom) and person.has_node(top) and nx.has_path(person, bottom, top)


def test_unseen_treads_across_a_flight_between_its_walls_are_tread():
    # two treads (0.54 m of the run) without a point across the whole width of a flight: between its walls
    # and the treads seen below and above they are tread, at heights rising from one to the other; with
    # both sides open the patch runs out beside the flight and says nothing
    assert _person_climbs(_flight_with_unseen_treads(unseen_steps=range(6, 8), walls=True))
    assert not _person_climbs(_flight_with_unseen_treads(unseen_steps=range(6, 8), walls=False))


def test_a_flight_measured_short_of_its_floor_is_carried_on_to_it():
    # the first four treads (0.7 m of rise) unseen and unmeasured: the flight's pitch leads on to the floor
    # it starts from, so a person climbs from it; a box standing there is no tread
    assert _person_climbs(_flight_with_unseen_treads(unseen_steps=range(1, 5), walls=False,
                                                     floor_under=False))
    assert not _person_climbs(_flight_with_unseen_treads(unseen_steps=range(1, 5), walls=False,
                                                         floor_under=False, obstacle=True))

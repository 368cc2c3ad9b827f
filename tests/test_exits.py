"""Exits: floor nodes at openings in the outer boundary, on hand-built rooms and a processed building."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.graph.types import NODE_FLOOR, ClearanceRaster, NavGraph, assemble_graph
from app.outputs.exits import exits_feature_collection, find_exits

CELL_M = 0.05
NODE_M = 0.4


def room_graph(width_m: float = 4.0, depth_m: float = 3.0) -> NavGraph:
    """One walkable rectangular floor [0, width) x [0, depth) at z = 0 tiled by 0.4 m floor nodes."""
    nx, ny = round(width_m / CELL_M), round(depth_m / CELL_M)
    raster = ClearanceRaster(
        storey=0,
        kind=NODE_FLOOR,
        origin_xy_m=np.zeros(2),
        cell_m=CELL_M,
        clearance_m=np.full((nx, ny), 0.5, np.float32),
        surface_z_m=np.zeros((nx, ny), np.float32),
        headroom_m=np.full((nx, ny), 2.5, np.float32),
    )
    cx, cy = np.meshgrid(
        np.arange(NODE_M / 2, width_m, NODE_M), np.arange(NODE_M / 2, depth_m, NODE_M), indexing="ij"
    )
    xyz = np.column_stack([cx.ravel(), cy.ravel(), np.zeros(cx.size)])
    n = xyz.shape[0]
    return assemble_graph(
        node_xyz=xyz,
        node_storey=np.zeros(n, np.int16),
        node_kind=np.zeros(n, np.int8),
        node_size_m=np.full(n, NODE_M, np.float32),
        node_clearance_m=np.full(n, 0.5, np.float32),
        node_headroom_m=np.full(n, 2.5, np.float32),
        node_layer=np.zeros(n, np.int16),
        pair_a=np.zeros(0, np.int64),
        pair_b=np.zeros(0, np.int64),
        max_step_m=0.2,
        clearance_rasters=(raster,),
        leaf_size_m=CELL_M,
    )


def wall_points(
    x0: float, y0: float, x1: float, y1: float, z_m: tuple[float, float] = (0.0, 2.6)
) -> np.ndarray:
    """Leaf centres of a one-leaf-thick wall sheet from (x0, y0) to (x1, y1), every leaf up to z_m."""
    length = max(abs(x1 - x0), abs(y1 - y0))
    t = np.linspace(0, 1, max(2, round(length / CELL_M) + 1))
    z = np.arange(z_m[0] + CELL_M / 2, z_m[1], CELL_M)
    xy = np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)])
    return np.column_stack([np.repeat(xy, z.size, axis=0), np.tile(z, xy.shape[0])])


def enclosure(
    gap: tuple[float, float] | None,
    *,
    width_m: float = 4.0,
    depth_m: float = 3.0,
    sill_m: float | None = None,
) -> np.ndarray:
    """Walls around the room one leaf outside it; ``gap`` = (x0, x1) open in the south wall.

    ``sill_m``: the gap is a window, its wall kept up to this height.
    """
    w = -CELL_M / 2  # centre of the leaf row just outside the walkable cells
    south = [wall_points(w, w, width_m - w, w)]
    if gap is not None:
        south = [wall_points(w, w, gap[0], w), wall_points(gap[1], w, width_m - w, w)]
        if sill_m is not None:
            south.append(wall_points(gap[0], w, gap[1], w, (0.0, sill_m)))
    return np.concatenate(
        [
            *south,
            wall_points(w, depth_m - w, width_m - w, depth_m - w),
            wall_points(w, w, w, depth_m - w),
            wall_points(width_m - w, w, width_m - w, depth_m - w),
        ]
    )


def test_a_door_gap_in_the_outer_wall_gives_one_exit_at_the_door() -> None:
    graph = room_graph()
    exits = find_exits(graph, enclosure((1.5, 2.5)))
    assert len(exits) == 1
    x, y, _ = exits.xyz_m[0]
    assert 1.5 <= x <= 2.5 and y < NODE_M  # the node in the doorway, in the first row of nodes
    assert exits.width_m[0] == pytest.approx(1.0, abs=0.15)
    assert exits.node[0] in exits.nodes[0]


@pytest.mark.parametrize(
    ("gap", "sill_m"),
    [(None, None), ((1.8, 2.1), None), ((1.0, 2.5), 0.9)],
    ids=["closed", "pinhole", "window"],
)
def test_no_exit_without_a_door_sized_opening(gap, sill_m) -> None:
    assert len(find_exits(room_graph(), enclosure(gap, sill_m=sill_m))) == 0


def test_an_interior_door_is_not_an_exit() -> None:
    graph = room_graph(width_m=6.0)
    partition = np.concatenate([wall_points(3.0, 0.0, 3.0, 1.0), wall_points(3.0, 2.0, 3.0, 3.0)])
    assert len(find_exits(graph, np.concatenate([enclosure(None, width_m=6.0), partition]))) == 0


def test_two_doors_on_two_sides_are_two_exits() -> None:
    walls = enclosure((0.8, 1.8))
    east_x = 4.0 + CELL_M / 2
    keep = ~((np.abs(walls[:, 0] - east_x) < 1e-6) & (walls[:, 1] > 1.0) & (walls[:, 1] < 2.1))
    exits = find_exits(room_graph(), walls[keep])
    assert len(exits) == 2
    assert sorted(np.round(exits.xyz_m[:, 0] > 3.0).tolist()) == [0, 1]


def test_feature_collection_has_one_point_per_exit() -> None:
    graph = room_graph()
    exits = find_exits(graph, enclosure((1.5, 2.5)))
    collection = exits_feature_collection(exits, exits.xyz_m + 100.0, crs="EPSG:28992")
    (feature,) = collection["features"]
    assert feature["geometry"]["coordinates"] == pytest.approx((exits.xyz_m[0] + 100.0).tolist())
    assert feature["properties"]["storey"] == 0 and feature["properties"]["node_id"] == int(exits.node[0])


@pytest.mark.slow
def test_the_generated_entrance_is_the_one_exit_of_a_processed_building(tmp_path: Path) -> None:
    """A synthetic building with an entrance in its -x wall: its own graph and leaves give exactly that exit,
    and the firefighter's nearest-exit route from the far end of the building walks out through it."""
    from app import pipeline
    from app.demo import exit_points
    from app.outputs.route_geojson import route_from_dir
    from app.synth import BuildingSpec, generate, write_scan

    spec = BuildingSpec(storeys=1, stair_directions=(), furniture_density=0.3, entrance_width_m=1.2, seed=4)
    scan = write_scan(generate(spec), tmp_path / "entrance.laz")[0]
    result = pipeline.process(scan, tmp_path / "out")
    exits = exit_points(result)
    width_m = spec.footprint_m[1]
    assert exits.shape == (1, 3)
    assert exits[0, 0] < 0.5 and abs(exits[0, 1] - width_m / 2) < 0.6  # at the entrance, not elsewhere
    closed = generate(spec.replace(entrance_width_m=None))
    closed_path = write_scan(closed, tmp_path / "closed.laz")[0]
    assert len(exit_points(pipeline.process(closed_path, tmp_path / "closed"))) == 0
    far_end = result.frame.to_input(result.graph.node_xyz[[int(np.argmax(result.graph.node_xyz[:, 0]))]])[0]
    feature = route_from_dir(tmp_path / "out", far_end.tolist(), exits.tolist(), "firefighter")
    assert feature["properties"]["reachable"]
    # the route ends in the doorway (where a 0.8 m wide firefighter still fits: inside the exit node's reach)
    assert np.linalg.norm(np.subtract(feature["geometry"]["coordinates"][-1][:2], exits[0, :2])) < 0.5

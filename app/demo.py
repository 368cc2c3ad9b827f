"""``octonav demo``: the main job on a bundled synthetic building, end to end, with a multi-storey route."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from app import pipeline
from app import synth as synthetic
from app.db.settings import database_url
from app.errors import OctonavError
from app.graph.types import NODE_FLOOR
from app.outputs.route_geojson import route_from_dir
from app.profiles import BUILTIN_PROFILES
from app.routing.profile_graph import profile_components

#: the demo building: two furnished storeys joined by a straight flight, entered from outside at storey 0
DEMO_SPEC = "simple"
DEMO_ENTRANCE_WIDTH_M = 1.2
DEMO_PROFILES = ("person", "firefighter", "wheelchair")


def route_ends(result: pipeline.ProcessResult) -> tuple[np.ndarray, np.ndarray]:
    """Start on the lowest storey and goal on the highest, both in input coordinates.

    The points are chosen from the processed building itself (never from the generator's truth), on each
    storey's main floor (its largest floor layer): the goal is the roomiest node of the highest storey; the
    start, among the roomiest of the lowest storey that the widest built-in profile allowed on stairs (the
    firefighter) reaches from the goal, the one farthest from it, so the demo shows a route for every actor
    the building admits. Without such a node the start is the farthest of the roomiest.
    """
    graph = result.graph
    floor = graph.node_kind == NODE_FLOOR
    lowest, highest = int(graph.node_storey[floor].min()), int(graph.node_storey[floor].max())

    def roomiest(storey: int) -> np.ndarray:
        pick = np.flatnonzero(floor & (graph.node_storey == storey))
        # the storey's main floor, not a landing or a dais numbered with it
        layers, counts = np.unique(graph.node_layer[pick], return_counts=True)
        pick = pick[graph.node_layer[pick] == layers[np.argmax(counts)]]
        return pick[graph.node_clearance_m[pick] >= np.quantile(graph.node_clearance_m[pick], 0.9)]

    goal_nodes, start_nodes = roomiest(highest), roomiest(lowest)
    goal_node = goal_nodes[np.argmax(graph.node_clearance_m[goal_nodes])]
    widest = max((p for p in BUILTIN_PROFILES.values() if p.stairs_allowed), key=lambda p: p.radius_m)
    component = profile_components(graph, widest)
    reached = start_nodes[component[start_nodes] == component[goal_node]]
    if component[goal_node] >= 0 and reached.size:
        start_nodes = reached
    goal = graph.node_xyz[goal_node]
    start = graph.node_xyz[
        start_nodes[np.argmax(np.linalg.norm(graph.node_xyz[start_nodes, :2] - goal[:2], axis=1))]
    ]
    return result.frame.to_input(start[None])[0], result.frame.to_input(goal[None])[0]


def exit_points(result: pipeline.ProcessResult) -> np.ndarray:
    """Input coordinates (k, 3) of the building's exits, found from its own graph and occupied leaves."""
    from app.outputs.exits import find_exits

    frame, full = result.octree.frame, result.octree.full
    occupied_centres = frame.centres(full.ijk)
    exits = find_exits(result.graph, occupied_centres)
    return result.frame.to_input(exits.xyz_m) if len(exits) else np.zeros((0, 3))


def describe(feature: dict[str, Any]) -> str:
    props = feature["properties"]
    if not props.get("reachable"):
        return f"no route ({props.get('reason')})"
    return (
        f"{props['length_m']:.1f} m, storeys {props['storeys']}, stairs {props['uses_stairs']}, "
        f"min clearance {props['min_clearance_m']:.2f} m, {props['walking_time_s']:.0f} s"
    )


def run(work_dir: Path, console: Console) -> None:
    """Generate, process into files and the database, route across storeys, print where everything is."""
    work_dir.mkdir(parents=True, exist_ok=True)
    scan_path, out_dir = work_dir / "building.laz", work_dir / "out"
    console.print(f"[bold]1/4[/] generating synthetic building {DEMO_SPEC!r} -> {scan_path}")
    spec = synthetic.SUITE[DEMO_SPEC].replace(entrance_width_m=DEMO_ENTRANCE_WIDTH_M)
    synthetic.write_scan(synthetic.generate(spec), scan_path)
    url = database_url()
    console.print(f"[bold]2/4[/] processing into {out_dir} and the database {url.split('@')[-1]}")
    result = pipeline.process(scan_path, out_dir, database_url=url, name="demo building")
    console.print("[bold]3/4[/] result")
    from app.cli import print_summary

    print_summary(result.summary, console)
    start, goal = route_ends(result)
    console.print(f"[bold]4/4[/] routes from {np.round(start, 2).tolist()} to {np.round(goal, 2).tolist()}")
    for profile in DEMO_PROFILES:
        try:
            feature = route_from_dir(out_dir, start.tolist(), goal.tolist(), profile)
        except OctonavError as error:
            console.print(f"  {profile:12s} error: {error}")
            continue
        console.print(f"  {profile:12s} {describe(feature)}")
        if profile == DEMO_PROFILES[0] and feature["properties"].get("reachable"):
            for step in feature["properties"]["steps"]:
                console.print(f"      {step}")
    exits_input = exit_points(result)
    console.print(f"  exits found: {len(exits_input)} {np.round(exits_input, 2).tolist()}")
    if len(exits_input):
        feature = route_from_dir(out_dir, goal.tolist(), exits_input.tolist(), "firefighter")
        console.print(f"  firefighter from the goal to the nearest exit: {describe(feature)}")
    from app.viewer.page import write_view

    view_path = write_view(out_dir, work_dir / "view.html")
    x0, y0, z0 = np.round(start, 3)
    x1, y1, z1 = np.round(goal, 3)
    console.print(f"building id in the database: {result.building_id}")
    console.print(f"viewer:  {view_path.resolve().as_uri()}#from={x0},{y0},{z0}&to={x1},{y1},{z1}")
    console.print(
        f"outputs: {out_dir / 'labelled.laz'}, {out_dir / 'summary.json'}, {out_dir / pipeline.GRAPH_FILE}"
    )
    console.print(
        f"try:     octonav route {out_dir} --from {x0},{y0},{z0} --to {x1},{y1},{z1} --profile firefighter"
    )
    console.print(f"         octonav evaluate {out_dir} --truth {scan_path.with_suffix('.truth.npz')}")
    console.print(f"         octonav plot {out_dir}    # diagnostic PNGs, linked from the viewer")

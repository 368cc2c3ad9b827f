"""The evidence behind a processed building's labels, recomputed from its output files.

``octonav process`` keeps only the results (labels, storeys, stairs, the graph), not the histograms and
filter responses they were read from. Those follow again from ``labelled.laz``: its points hold the input
coordinates, so the octree and the enrichment stages run once more on them under the configuration recorded
in ``summary.json`` (and the trajectory, when it is still there). The frame is the rounded one of
``summary.json``, so an odd leaf at a cell boundary may differ from the original run; the plots are
diagnostics, the labels in ``labelled.laz`` stay the reference.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app import pipeline
from app.config import PipelineConfig
from app.enrich.normals import classify_orientation
from app.frame import LocalFrame
from app.graph.types import NODE_FLOOR, NavGraph, load_npz
from app.io import read_trajectory
from app.octree import build as octree_build
from app.octree.types import Octree
from app.outputs.route_geojson import load_frame
from app.profiles import load_profile
from app.routing import Route, load_router
from app.timing import BuildContext
from app.viewer.scene import read_labelled


@dataclass(frozen=True)
class Diagnostics:
    """One building's octree, enrichment (with its evidence), graph and summary."""

    octree: Octree
    enrichment: pipeline.Enrichment
    orientation: np.ndarray
    """(n,) int8 ``ORIENT_*`` per full leaf (from the leaf normals)."""
    graph: NavGraph | None
    frame: LocalFrame
    summary: dict[str, Any]


def recompute(out_dir: Path) -> Diagnostics:
    """Run the octree and enrichment stages again on ``out_dir/labelled.laz``.

    Raises
    ------
    NotFound
        ``summary.json`` or ``labelled.laz`` is missing.
    """
    out_dir = Path(out_dir)
    frame = load_frame(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    config = PipelineConfig.from_dict(summary.get("config", {}))
    points = read_labelled(out_dir / "labelled.laz", frame)
    octree = octree_build.build_octree(points.xyz_m, config.octree)
    trajectory = Path(summary["trajectory"]) if summary.get("trajectory") else None
    trajectory_local = (frame.to_local(read_trajectory(trajectory, config.ingest))
                        if trajectory is not None and trajectory.is_file() else None)
    enrichment = pipeline.enrich(octree, trajectory_local, config, BuildContext())
    normals = enrichment.leaf_normals
    orientation = classify_orientation(
        normals, np.linalg.norm(normals, axis=1) > 0.5,
        horizontal_tolerance_deg=config.normals.horizontal_tolerance_deg,
        vertical_tolerance_deg=config.normals.vertical_tolerance_deg,
    )
    graph_path = out_dir / pipeline.GRAPH_FILE
    graph = load_npz(graph_path) if graph_path.is_file() else None
    return Diagnostics(octree, enrichment, orientation, graph, frame, summary)


def default_route_ends(graph: NavGraph) -> tuple[np.ndarray, np.ndarray] | None:
    """Start and goal (local frame) for an example route: the roomiest floor node of the lowest and the
    highest storey (of two floor nodes far apart when there is one storey); None without floor nodes."""
    floor = np.flatnonzero(graph.node_kind == NODE_FLOOR)
    if floor.size == 0:
        return None
    storeys = graph.node_storey[floor]
    low, high = floor[storeys == storeys.min()], floor[storeys == storeys.max()]
    goal = high[np.argmax(graph.node_clearance_m[high])]
    roomy = low[graph.node_clearance_m[low] >= np.quantile(graph.node_clearance_m[low], 0.9)]
    start = roomy[np.argmax(np.linalg.norm(graph.node_xyz[roomy, :2] - graph.node_xyz[goal, :2], axis=1))]
    return graph.node_xyz[start], graph.node_xyz[goal]


def example_route(out_dir: Path, graph: NavGraph, profile_name: str = "person",
                  ends_local: tuple[np.ndarray, np.ndarray] | None = None) -> Route | None:
    """A route for the clearance maps: between ``ends_local`` or :func:`default_route_ends`; None if none."""
    from app.errors import NoRoute, OutsideBuilding

    ends = ends_local or default_route_ends(graph)
    if ends is None:
        return None
    try:
        router = load_router(Path(out_dir) / pipeline.GRAPH_FILE)
        return router.route(ends[0], ends[1], load_profile(profile_name))
    except (NoRoute, OutsideBuilding):
        return None

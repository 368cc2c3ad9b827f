"""Navigation graph on walkable space: storey floors from the octree cut, stairs at leaf resolution
(thesis 3.3), with clearance and headroom on every node so any actor profile filters the same graph."""

from app.graph.build import build_graph
from app.graph.types import (
    EDGE_FLOOR,
    EDGE_STAIR,
    EDGE_TRANSITION,
    NODE_FLOOR,
    NODE_STAIR,
    ClearanceRaster,
    NavGraph,
    load_npz,
    save_npz,
)

__all__ = [
    "EDGE_FLOOR",
    "EDGE_STAIR",
    "EDGE_TRANSITION",
    "NODE_FLOOR",
    "NODE_STAIR",
    "ClearanceRaster",
    "NavGraph",
    "build_graph",
    "load_npz",
    "save_npz",
]

"""The linear octree: Morton codes, full and maximal empty leaves, face neighbours across levels."""

from app.octree.build import build_full_leaves, build_octree, frame_for
from app.octree.empty import empty_leaves
from app.octree.morton import (
    cell_centres,
    children,
    decode,
    encode,
    encode_checked,
    node_bounds,
    parent,
)
from app.octree.neighbours import (
    FACE_DIRECTIONS,
    FaceEdges,
    concatenated_leaves,
    face_neighbours,
    full_face_neighbours,
)
from app.octree.types import EmptyLeaves, FullLeaves, Octree, OctreeFrame

__all__ = [
    "FACE_DIRECTIONS",
    "EmptyLeaves",
    "FaceEdges",
    "FullLeaves",
    "Octree",
    "OctreeFrame",
    "build_full_leaves",
    "build_octree",
    "cell_centres",
    "children",
    "concatenated_leaves",
    "decode",
    "empty_leaves",
    "encode",
    "encode_checked",
    "face_neighbours",
    "frame_for",
    "full_face_neighbours",
    "node_bounds",
    "parent",
]

"""The navigation graph of one building: layers, clearance, nodes and edges (thesis 3.3).

Steps: (1) one layer per storey floor, stair flight and landing with its standable cells and headroom
(:mod:`app.graph.walkable`); (2) clearance per layer, with the layers each one meets
(:mod:`app.graph.clearance`); (3) floor nodes from the octree cut (:mod:`app.graph.cut`) and squares over
the rest (:mod:`app.graph.cover`), stair nodes one per standable cell; (4) edges between nodes whose
footprints share an xy face, within a layer and between layers, when the step between their surfaces is at
most ``max_step_m`` (so storeys connect through their flights). Edge lengths are 3D centre distances.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.arrays import unique_ints
from app.config import GraphConfig, check_graph_config
from app.frame import cell_corners
from app.graph.clearance import layer_clearances
from app.graph.cover import FloorNodes, floor_nodes
from app.graph.cut import EmptyBoxes, cut_blocks, cut_row, empty_boxes, floor_layer
from app.graph.stairs import FlightLike, LandingLike, flight_layer, landing_layer
from app.graph.types import (
    NODE_FLOOR,
    NODE_STAIR,
    ClearanceRaster,
    NavGraph,
    assemble_graph,
)
from app.graph.walkable import Layer, drop_pockets, leaf_columns
from app.octree.types import FullLeaves, Octree, OctreeFrame
from app.protocols import StoreyLike

_FACE_OFFSETS = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.int64)


def _layers(
    octree: Octree,
    leaf_class: np.ndarray,
    storeys: Sequence[StoreyLike],
    flights: Sequence[FlightLike],
    landings: Sequence[LandingLike],
    block_cells: int,
    cfg: GraphConfig,
    transient: np.ndarray | None = None,
) -> tuple[list[Layer], list[np.ndarray]]:
    full = octree.full
    if transient is not None and transient.any():
        # what the scanner's carrier walked through is free space, whatever the scan shows there
        keep = ~transient
        full = FullLeaves(codes=full.codes[keep], ijk=full.ijk[keep], counts=full.counts[keep],
                          sum_xyz=full.sum_xyz[keep], sum_outer=full.sum_outer[keep])
        leaf_class = leaf_class[keep]
    columns = leaf_columns(octree.frame, full, leaf_class)
    layers, joinable = [], []
    for storey in storeys:
        # a landing the stair stage measured is a stair layer; one only the storey stage saw is a floor
        if storey.landing and any(abs(storey.floor_z_m - land.z_m) <= cfg.max_step_m for land in landings):
            continue
        layer = floor_layer(
            columns,
            storey=int(storey.number),
            floor_z_m=float(storey.floor_z_m),
            block_cells=block_cells,
            cfg=cfg,
        )
        if layer is not None:
            layers.append(layer)
            joinable.append(np.ones(layer.shape, dtype=bool))
    level_z = [float(storey.floor_z_m) for storey in storeys]
    for layer, join in [flight_layer(f, columns, cfg, level_z) for f in flights] + [
        landing_layer(land, columns, cfg) for land in landings
    ]:
        layers.append(layer)
        joinable.append(join)
    return layers, joinable


def _adjacent_pairs(label: np.ndarray) -> np.ndarray:
    """(p, 2) labels of xy face-adjacent cells with different labels (both >= 0), with repeats."""
    pairs = []
    for a, b in ((label[:-1, :], label[1:, :]), (label[:, :-1], label[:, 1:])):
        hit = (a >= 0) & (b >= 0) & (a != b)
        pairs.append(np.stack([a[hit], b[hit]], axis=1))
    return np.concatenate(pairs)


def _cross_pairs(label_a: np.ndarray, layer_a: Layer, label_b: np.ndarray, layer_b: Layer) -> np.ndarray:
    """(p, 2) node pairs of layer ``a``'s cells and layer ``b``'s cells at the same or a face-adjacent xy."""
    cells = np.argwhere(label_a >= 0)
    shift = np.asarray(layer_a.origin_cell) - np.asarray(layer_b.origin_cell)
    pairs = []
    for offset in _FACE_OFFSETS:
        at = cells + shift + offset
        inside = (at >= 0).all(axis=1) & (at[:, 0] < label_b.shape[0]) & (at[:, 1] < label_b.shape[1])
        other = label_b[at[inside, 0], at[inside, 1]]
        mine = label_a[cells[inside, 0], cells[inside, 1]]
        pairs.append(np.stack([mine, other], axis=1)[other >= 0])
    return np.concatenate(pairs)


def _paint(shape: tuple[int, int], corner: np.ndarray, size: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(nx, ny) int64 raster of node ids (-1 where no node), each node covering its square footprint."""
    label = np.full(shape, -1, dtype=np.int64)
    for side in np.unique(size).tolist():
        pick = size == side
        ar = np.arange(side)
        c = corner[pick]
        label[c[:, 0, None, None] + ar[None, :, None], c[:, 1, None, None] + ar[None, None, :]] = ids[
            pick, None, None
        ]
    return label


def build_graph(
    octree: Octree,
    leaf_class: np.ndarray,
    storeys: Sequence[StoreyLike],
    flights: Sequence[FlightLike] = (),
    landings: Sequence[LandingLike] = (),
    *,
    cfg: GraphConfig,
    transient: np.ndarray | None = None,
) -> NavGraph:
    """Navigation graph of the walkable space of an enriched octree.

    Parameters
    ----------
    octree : Octree
    leaf_class : (n_full,) uint8
        ``LeafClass`` code of every full leaf.
    storeys : sequence of Storey
        Storey floors (and landings the storey stage found), local frame.
    flights, landings : sequences of StairFlight and StairLanding
        From the stair stage, local frame.
    cfg : GraphConfig
    transient : (n_full,) bool, optional
        Leaves inside the body the scanner's carrier swept (:mod:`app.enrich.walked`): free space for the
        graph.

    Returns
    -------
    NavGraph

    Raises
    ------
    InvalidConfig
        If ``cfg`` is outside its limits or a flight has an unknown direction.
    ValueError
        If ``leaf_class`` does not have one entry per full leaf.
    """
    frame, leaf = octree.frame, octree.frame.leaf_size_m
    check_graph_config(cfg, leaf)
    if np.shape(leaf_class) != (len(octree.full),):
        raise ValueError(f"leaf_class must have shape ({len(octree.full)},), got {np.shape(leaf_class)}")
    block_cells = frame.power_of_two_cells_within(cfg.max_node_size_m)
    layers, joinable = _layers(octree, leaf_class, storeys, flights, landings, block_cells, cfg, transient)
    min_cells = frame.leaves_covering_area(cfg.min_region_m2)
    standables = [drop_pockets(layer.standable(cfg.min_headroom_m), min_cells=min_cells) for layer in layers]
    clearances = layer_clearances(
        layers,
        standables,
        joinable,
        cell_m=leaf,
        body_top_m=cfg.body_top_m,
        join_height_m=cfg.join_height_m,
        # a passage whose middle is clearer than the cap by the tolerance still leaves every block >= cap
        passage_below_m=cfg.clearance_cap_m + cfg.clearance_tolerance_m,
        tolerance_m=cfg.clearance_tolerance_m,
        min_clearance_m=cfg.min_actor_half_width_m,
    )
    boxes = empty_boxes(octree.empty, frame.depth) if any(x.kind == NODE_FLOOR for x in layers) else None
    nodes = [
        _layer_nodes(layer, standable, clearance, middles, boxes, octree.frame, block_cells, cfg)
        for layer, standable, (clearance, middles) in zip(layers, standables, clearances, strict=True)
    ]
    labels, n_nodes = [], 0
    for layer, own in zip(layers, nodes, strict=True):
        n = own.corner.shape[0]
        labels.append(_paint(layer.shape, own.corner, own.size, np.arange(n_nodes, n_nodes + n)))
        n_nodes += n
    src, dst = _unique_edges(_layer_pairs(layers, labels), n_nodes)
    rasters = tuple(
        _clearance_raster(layer, standable, clearance, frame)
        for layer, standable, (clearance, _) in zip(layers, standables, clearances, strict=True)
    )
    return _assemble(layers, nodes, src, dst, rasters, frame, cfg)


def _layer_nodes(
    layer: Layer,
    standable: np.ndarray,
    clearance: np.ndarray,
    middles: np.ndarray,
    boxes: EmptyBoxes | None,
    frame: OctreeFrame,
    block_cells: int,
    cfg: GraphConfig,
) -> FloorNodes:
    """The nodes of one layer (step 3): a floor's from the octree cut and the squares over the rest, a stair
    layer's one per standable cell."""
    if layer.kind != NODE_FLOOR:
        corner = np.argwhere(standable).astype(np.int64)
        size = np.ones(corner.shape[0], dtype=np.int64)
        return FloorNodes(corner, size, clearance[standable], layer.headroom_m[standable])
    assert boxes is not None
    k_cut = cut_row(
        float(layer.ref_z_m.flat[0]),
        frame,
        body_bottom_m=cfg.body_bottom_m,
        multiple=cfg.cut_multiple,
        max_multiple=block_cells,
    )
    corner, size = cut_blocks(boxes, k_cut, layer.origin_cell, layer.shape, block_cells)
    return floor_nodes(corner, size, standable, clearance, layer.headroom_m, middles, cfg)


def _layer_pairs(layers: Sequence[Layer], labels: Sequence[np.ndarray]) -> np.ndarray:
    """(m, 2) int64 node pairs whose footprints share an xy face (step 4), within each layer and between a
    stair layer and the floors and later stair layers it meets (repeats included)."""
    pairs = [np.zeros((0, 2), dtype=np.int64)]
    for a, layer in enumerate(layers):
        pairs.append(_adjacent_pairs(labels[a]))
        if layer.kind == NODE_STAIR:
            pairs += [
                _cross_pairs(labels[a], layer, labels[b], other)
                for b, other in enumerate(layers)
                if b != a and (other.kind == NODE_FLOOR or b > a)
            ]
    return np.concatenate(pairs)


def _clearance_raster(
    layer: Layer, standable: np.ndarray, clearance: np.ndarray, frame: OctreeFrame
) -> ClearanceRaster:
    """The clearance raster of one layer as the graph stores it (nothing off its standable cells)."""
    return ClearanceRaster(
        storey=layer.storey,
        kind=layer.kind,
        origin_xy_m=cell_corners(layer.origin_cell, frame.origin[:2], frame.leaf_size_m),
        cell_m=frame.leaf_size_m,
        clearance_m=clearance,
        surface_z_m=np.where(standable, layer.surface_z_m, np.nan).astype(np.float32),
        headroom_m=np.where(standable, layer.headroom_m, 0).astype(np.float32),
    )


def _assemble(
    layers: Sequence[Layer],
    nodes: Sequence[FloorNodes],
    src: np.ndarray,
    dst: np.ndarray,
    rasters: tuple[ClearanceRaster, ...],
    frame: OctreeFrame,
    cfg: GraphConfig,
) -> NavGraph:
    """The graph of the layers' nodes (local-frame centres on their surfaces) and the node pairs."""
    parts: dict[str, list[np.ndarray]] = {
        k: [] for k in ("xyz", "size", "clear", "head", "layer", "kind", "storey")
    }
    for index, (layer, own) in enumerate(zip(layers, nodes, strict=True)):
        n = own.corner.shape[0]
        centre_cells = np.asarray(layer.origin_cell) + own.corner + own.size[:, None] / 2.0
        surface = (layer.ref_z_m if layer.kind == NODE_FLOOR else layer.surface_z_m)[
            own.corner[:, 0], own.corner[:, 1]
        ]
        parts["xyz"].append(
            np.column_stack(
                [cell_corners(centre_cells, frame.origin[:2], frame.leaf_size_m), surface.astype(np.float64)]
            )
        )
        parts["size"].append(frame.length_m(own.size))
        parts["clear"].append(own.clearance_m)
        parts["head"].append(own.headroom_m)
        parts["layer"].append(np.full(n, index))
        parts["kind"].append(np.full(n, layer.kind))
        parts["storey"].append(np.full(n, layer.storey))

    def cat(key: str, dtype: type) -> np.ndarray:
        return np.concatenate(parts[key]).astype(dtype) if parts[key] else np.zeros(0, dtype=dtype)

    return assemble_graph(
        node_xyz=cat("xyz", np.float64).reshape(-1, 3),
        node_storey=cat("storey", np.int16),
        node_kind=cat("kind", np.int8),
        node_size_m=cat("size", np.float32),
        node_clearance_m=cat("clear", np.float32),
        node_headroom_m=cat("head", np.float32),
        node_layer=cat("layer", np.int16),
        pair_a=src,
        pair_b=dst,
        max_step_m=cfg.max_step_m,
        clearance_rasters=rasters,
        leaf_size_m=float(frame.leaf_size_m),
    )


def _unique_edges(pairs: np.ndarray, n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Undirected node pairs once each, as (src, dst) with src < dst, sorted."""
    lo, hi = np.minimum(pairs[:, 0], pairs[:, 1]), np.maximum(pairs[:, 0], pairs[:, 1])
    keys = unique_ints(lo * max(n_nodes, 1) + hi)
    return keys // max(n_nodes, 1), keys % max(n_nodes, 1)

"""IndoorGML 1.0 (OGC 14-005r3) core export of the walkable space and its dual graph.

Primal space: one ``CellSpace`` per walkable region, i.e. per connected piece of walkable cells of each graph
layer (a storey floor, a stair flight, a landing), with a ``Geometry2D`` polygon traced around its cells
(holes kept) and z taken from the walking surface under each vertex. Dual space: one ``State`` per cell
(its walkable centroid) and one ``Transition`` per pair of cells joined by navigation-graph edges, with the
mean crossing point of those edges as the bend of its line. Multi-layer by storey: one ``SpaceLayer`` per
storey (flights belong to their lower storey, landings to the storey whose band they lie in); cell pairs in
different storeys (the head of a flight on the floor above) are ``InterLayerConnection``s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from lxml import etree
from scipy import ndimage
from skimage.measure import approximate_polygon, find_contours

from app.graph.types import NODE_FLOOR, NavGraph

CORE_NS = "http://www.opengis.net/indoorgml/1.0/core"
GML_NS = "http://www.opengis.net/gml/3.2"
XLINK_NS = "http://www.w3.org/1999/xlink"
_NSMAP = {None: CORE_NS, "gml": GML_NS, "xlink": XLINK_NS}
_GML_ID = f"{{{GML_NS}}}id"
_HREF = f"{{{XLINK_NS}}}href"

ToOutput = Callable[[np.ndarray], np.ndarray]


def _el(parent: etree._Element, tag: str, ns: str = CORE_NS, **attrs: str) -> etree._Element:
    node = etree.SubElement(parent, f"{{{ns}}}{tag}")
    for key, value in attrs.items():
        node.set(_GML_ID if key == "gml_id" else _HREF if key == "href" else key, value)
    return node


def _gml(parent: etree._Element, tag: str, text: str | None = None, **attrs: str) -> etree._Element:
    node = _el(parent, tag, GML_NS, **attrs)
    if text is not None:
        node.text = text
    return node


def _positions(xyz: np.ndarray) -> str:
    return " ".join(f"{v:.4f}" for v in np.asarray(xyz, dtype=np.float64).ravel())


def cell_regions(
    graph: NavGraph, min_area_m2: float = 0.25
) -> tuple[list[tuple[int, int, np.ndarray]], np.ndarray]:
    """Walkable regions of every layer and the region of every node.

    Regions smaller than ``min_area_m2`` (scan specks narrower than a person's footprint) are left out.

    Returns
    -------
    regions : list of (layer, storey, mask)
        Connected walkable cells of a layer that hold at least one node; ``mask`` is the (nx, ny) bool
        cell mask of the region on its layer's raster.
    node_region : (n,) int64
        Index into ``regions`` of each node (-1 when its centre is on no walkable cell).
    """
    regions: list[tuple[int, int, np.ndarray]] = []
    node_region = np.full(graph.n_nodes, -1, dtype=np.int64)
    for layer, raster in enumerate(graph.clearance_rasters):
        labels, count = ndimage.label(raster.clearance_m > 0)
        on_layer = np.flatnonzero(graph.node_layer == layer)
        ij = np.floor((graph.node_xyz[on_layer, :2] - raster.origin_xy_m) / raster.cell_m).astype(np.int64)
        ij = np.clip(ij, 0, np.array(raster.shape) - 1)
        label_of_node = labels[ij[:, 0], ij[:, 1]]
        first = len(regions)
        regions.extend((layer, int(raster.storey), labels == k) for k in range(1, count + 1))
        node_region[on_layer] = np.where(label_of_node > 0, first + label_of_node - 1, -1)
    # specks of walkable cells too small to hold a node are no region anyone can be in
    used = np.unique(node_region[node_region >= 0])
    cell_m2 = np.array([graph.clearance_rasters[layer].cell_m ** 2 for layer, _, _ in regions])
    used = used[np.array([regions[i][2].sum() for i in used]) * cell_m2[used] >= min_area_m2]
    renumber = np.full(len(regions) + 1, -1, dtype=np.int64)
    renumber[used] = np.arange(used.size)
    return [regions[i] for i in used], renumber[node_region]


def _rings(graph: NavGraph, layer: int, mask: np.ndarray) -> list[np.ndarray]:
    """Boundary rings of a region in the local frame, exterior first; (k, 3) closed, z on the surface."""
    raster = graph.clearance_rasters[layer]
    padded = np.pad(mask, 1)
    contours = [approximate_polygon(c, tolerance=0.75) for c in find_contours(padded.astype(np.float32), 0.5)]
    contours = [c for c in contours if len(c) >= 4]

    def area(c: np.ndarray) -> float:
        return 0.5 * abs(float(np.dot(c[:-1, 0], c[1:, 1]) - np.dot(c[1:, 0], c[:-1, 1])))

    contours.sort(key=area, reverse=True)
    # surface z of the walkable cell nearest to each vertex
    _, nearest = ndimage.distance_transform_edt(~mask, return_indices=True)
    rings = []
    for contour in contours:
        cells = np.clip(np.round(contour - 1.0).astype(np.int64), 0, np.array(mask.shape) - 1)
        ni, nj = nearest[0][cells[:, 0], cells[:, 1]], nearest[1][cells[:, 0], cells[:, 1]]
        z = raster.surface_z_m[ni, nj].astype(np.float64)
        xy = raster.origin_xy_m + (contour - 1.0 + 0.5) * raster.cell_m
        rings.append(np.column_stack([xy, z]))
    return rings


def indoorgml_document(
    graph: NavGraph, to_output: ToOutput, *, srs_name: str, name: str = "building", min_area_m2: float = 0.25
) -> bytes:
    """The IndoorGML 1.0 core document (UTF-8 XML) of a building's walkable space.

    Parameters
    ----------
    graph : NavGraph
        The navigation graph in the local frame.
    to_output : callable
        Maps (k, 3) local-frame coordinates to the output CRS (input coordinates or a world CRS).
    srs_name : str
        ``srsName`` of every geometry, e.g. ``"urn:ogc:def:crs:EPSG::28992"`` or ``"local"``.
    min_area_m2 : float
        Smallest walkable region that becomes a CellSpace [m²].
    """
    regions, node_region = cell_regions(graph, min_area_m2)
    centroids = np.zeros((len(regions), 3))
    for index, (layer, _, mask) in enumerate(regions):
        raster = graph.clearance_rasters[layer]
        ij = np.argwhere(mask)
        centroids[index, :2] = raster.origin_xy_m + (ij.mean(axis=0) + 0.5) * raster.cell_m
        centroids[index, 2] = float(np.mean(raster.surface_z_m[mask]))
    storey_of = np.array([r[1] for r in regions], dtype=np.int64)

    # dual edges: graph edges whose ends lie in different regions, one transition per region pair
    a, b = node_region[graph.edge_src], node_region[graph.edge_dst]
    crossing = (a >= 0) & (b >= 0) & (a != b)
    pair = np.sort(np.column_stack([a[crossing], b[crossing]]), axis=1)
    mid = (graph.node_xyz[graph.edge_src[crossing]] + graph.node_xyz[graph.edge_dst[crossing]]) / 2
    pairs, inverse = np.unique(pair.reshape(-1, 2), axis=0, return_inverse=True)
    inverse = inverse.ravel()
    bends = np.zeros((len(pairs), 3))
    if len(pairs):
        np.add.at(bends, inverse, mid)
        bends /= np.bincount(inverse, minlength=len(pairs))[:, None]

    root = etree.Element(f"{{{CORE_NS}}}IndoorFeatures", nsmap=_NSMAP)
    root.set(_GML_ID, "IF1")
    _gml(root, "name", name)
    all_xyz = to_output(np.vstack([centroids, graph.node_xyz]))
    envelope = _gml(_gml(root, "boundedBy"), "Envelope", srsName=srs_name, srsDimension="3")
    _gml(envelope, "lowerCorner", _positions(all_xyz.min(axis=0)))
    _gml(envelope, "upperCorner", _positions(all_xyz.max(axis=0)))

    primal = _el(_el(root, "primalSpaceFeatures"), "PrimalSpaceFeatures", gml_id="PS1")
    for index, (layer, storey, mask) in enumerate(regions):
        kind = "floor" if graph.clearance_rasters[layer].kind == NODE_FLOOR else "stair"
        cell = _el(_el(primal, "cellSpaceMember"), "CellSpace", gml_id=f"C{index}")
        _gml(cell, "description", f"{kind} of storey {storey}, graph layer {layer}")
        _gml(cell, "name", f"{kind} {storey}.{index}")
        polygon = _gml(
            _el(cell, "Geometry2D"), "Polygon", gml_id=f"C{index}_G", srsName=srs_name, srsDimension="3"
        )
        for ring_index, ring in enumerate(_rings(graph, layer, mask)):
            holder = _gml(polygon, "exterior" if ring_index == 0 else "interior")
            _gml(_gml(holder, "LinearRing"), "posList", _positions(to_output(ring)))
        _el(cell, "duality", href=f"#S{index}")

    graph_el = _el(root, "MultiLayeredGraph", gml_id="MLG1")
    layers_el = _el(graph_el, "spaceLayers", gml_id="SLS1")
    same = storey_of[pairs[:, 0]] == storey_of[pairs[:, 1]] if len(pairs) else np.zeros(0, bool)
    lines = [np.vstack([centroids[p], bend, centroids[q]]) for (p, q), bend in zip(pairs, bends, strict=True)]
    for storey in np.unique(storey_of).tolist():
        layer_el = _el(_el(layers_el, "spaceLayerMember"), "SpaceLayer", gml_id=f"SL{storey}")
        _gml(layer_el, "name", f"storey {storey}")
        _el(layer_el, "usage").text = "walkable space"
        _el(layer_el, "class").text = "TOPOGRAPHIC"
        nodes_el = _el(layer_el, "nodes", gml_id=f"N{storey}")
        for index in np.flatnonzero(storey_of == storey).tolist():
            state = _el(_el(nodes_el, "stateMember"), "State", gml_id=f"S{index}")
            _el(state, "duality", href=f"#C{index}")
            for t in np.flatnonzero(same & ((pairs[:, 0] == index) | (pairs[:, 1] == index))):
                _el(state, "connects", href=f"#T{t}")
            point = _gml(
                _el(state, "geometry"), "Point", gml_id=f"S{index}_G", srsName=srs_name, srsDimension="3"
            )
            _gml(point, "pos", _positions(to_output(centroids[index][None])))
        edges_el = _el(layer_el, "edges", gml_id=f"E{storey}")
        for t in np.flatnonzero(same & (storey_of[pairs[:, 0]] == storey) if len(pairs) else same):
            line = to_output(lines[t])
            transition = _el(_el(edges_el, "transitionMember"), "Transition", gml_id=f"T{t}")
            _el(
                transition, "weight"
            ).text = f"{float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()):.3f}"
            for end in pairs[t]:
                _el(transition, "connects", href=f"#S{end}")
            curve = _gml(
                _el(transition, "geometry"),
                "LineString",
                gml_id=f"T{t}_G",
                srsName=srs_name,
                srsDimension="3",
            )
            _gml(curve, "posList", _positions(line))
    between = np.flatnonzero(~same)
    if between.size:
        inter = _el(graph_el, "interEdges", gml_id="IE1")
        for t in between:
            connection = _el(
                _el(inter, "interLayerConnectionMember"), "InterLayerConnection", gml_id=f"ILC{t}"
            )
            _el(connection, "typeOfTopoExpression").text = "other. ADJACENT"
            _el(connection, "comment").text = "walkable connection between storeys (stair flight end)"
            for end in pairs[t]:
                _el(connection, "interConnects", href=f"#S{end}")
            for end in pairs[t]:
                _el(connection, "ConnectedLayers", href=f"#SL{storey_of[end]}")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)

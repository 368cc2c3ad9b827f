"""IndoorGML 1.0 (OGC 14-005r3) core export of the walkable space and its dual graph.

Primal space: one ``CellSpace`` per walkable region, i.e. per connected piece of walkable cells of each graph
layer (a storey floor, a stair flight, a landing), with a ``Geometry2D`` polygon traced around its cells
(holes kept) and z taken from the walking surface under each vertex. Dual space: one ``State`` per cell
(its walkable centroid) and one ``Transition`` per pair of cells joined by navigation-graph edges, with the
mean crossing point of those edges as the bend of its line. Multi-layer by storey: one ``SpaceLayer`` per
storey (flights belong to their lower storey, landings to the storey whose band they lie in); cell pairs in
different storeys (the head of a flight on the floor above) are ``InterLayerConnection``s.

The document is written as it is made (:func:`indoorgml_chunks`, lxml's incremental ``xmlfile``): one cell,
state or transition at a time, so beyond the graph's arrays and one region mask (cropped to its box) the
memory it takes does not grow with the building.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from lxml import etree
from scipy import ndimage
from skimage.measure import approximate_polygon, find_contours

from app.frame import cells_containing
from app.graph.types import NODE_FLOOR, NavGraph

CORE_NS = "http://www.opengis.net/indoorgml/1.0/core"
GML_NS = "http://www.opengis.net/gml/3.2"
XLINK_NS = "http://www.w3.org/1999/xlink"
_NSMAP = {None: CORE_NS, "gml": GML_NS, "xlink": XLINK_NS}
_GML_ID = f"{{{GML_NS}}}id"
_HREF = f"{{{XLINK_NS}}}href"

ToOutput = Callable[[np.ndarray], np.ndarray]


def _el(parent: etree._Element | None, tag: str, ns: str = CORE_NS, **attrs: str) -> etree._Element:
    """A new element, the last child of ``parent`` (or a free element, with the document's namespaces)."""
    qname = f"{{{ns}}}{tag}"
    node = etree.Element(qname, nsmap=_NSMAP) if parent is None else etree.SubElement(parent, qname)
    for key, value in attrs.items():
        node.set(_GML_ID if key == "gml_id" else _HREF if key == "href" else key, value)
    return node


def _gml(parent: etree._Element | None, tag: str, text: str | None = None, **attrs: str) -> etree._Element:
    node = _el(parent, tag, GML_NS, **attrs)
    if text is not None:
        node.text = text
    return node


def _positions(xyz: np.ndarray) -> str:
    return " ".join(f"{v:.4f}" for v in np.asarray(xyz, dtype=np.float64).ravel())


@dataclass(frozen=True)
class Region:
    """Connected walkable cells of one graph layer: a future CellSpace."""

    layer: int
    storey: int
    mask: np.ndarray
    """(a, b) bool: the region's cells within its bounding box on the layer's raster."""
    offset_ij: tuple[int, int]
    """Raster cell of the box's first corner."""

    def cells_ij(self) -> np.ndarray:
        """(k, 2) int64 raster cells of the region."""
        return np.argwhere(self.mask) + np.array(self.offset_ij)

    def surface_z_m(self, graph: NavGraph) -> np.ndarray:
        """(a, b) float32 walking-surface heights over the region's box."""
        i, j = self.offset_ij
        a, b = self.mask.shape
        return graph.clearance_rasters[self.layer].surface_z_m[i : i + a, j : j + b]


def cell_regions(graph: NavGraph, min_area_m2: float = 0.25) -> tuple[list[Region], np.ndarray]:
    """Walkable regions of every layer and the region of every node.

    Regions smaller than ``min_area_m2`` (scan specks narrower than a person's footprint) are left out.

    Returns
    -------
    regions : list of Region
        Connected walkable cells of a layer that hold at least one node, each mask cropped to its box.
    node_region : (n,) int64
        Index into ``regions`` of each node (-1 when its centre is on no walkable cell).
    """
    regions: list[Region] = []
    node_region = np.full(graph.n_nodes, -1, dtype=np.int64)
    for layer, raster in enumerate(graph.clearance_rasters):
        labels, _ = ndimage.label(raster.clearance_m > 0)
        on_layer = np.flatnonzero(graph.node_layer == layer)
        ij = cells_containing(graph.node_xyz[on_layer, :2], raster.origin_xy_m, raster.cell_m)
        ij = np.clip(ij, 0, np.array(raster.shape) - 1)
        label_of_node = labels[ij[:, 0], ij[:, 1]]
        first = len(regions)
        regions.extend(
            Region(layer, int(raster.storey), labels[box] == k, (box[0].start, box[1].start))
            for k, box in enumerate(ndimage.find_objects(labels), start=1)
        )
        node_region[on_layer] = np.where(label_of_node > 0, first + label_of_node - 1, -1)
    # specks of walkable cells too small to hold a node are no region anyone can be in
    used = np.unique(node_region[node_region >= 0])
    cell_m2 = np.array([graph.clearance_rasters[r.layer].cell_m ** 2 for r in regions])
    used = used[np.array([regions[i].mask.sum() for i in used]) * cell_m2[used] >= min_area_m2]
    renumber = np.full(len(regions) + 1, -1, dtype=np.int64)
    renumber[used] = np.arange(used.size)
    return [regions[i] for i in used], renumber[node_region]


def _rings(graph: NavGraph, region: Region) -> list[np.ndarray]:
    """Boundary rings of a region in the local frame, exterior first; (k, 3) closed, z on the surface."""
    raster, mask = graph.clearance_rasters[region.layer], region.mask
    padded = np.pad(mask, 1)
    contours = [approximate_polygon(c, tolerance=0.75) for c in find_contours(padded.astype(np.float32), 0.5)]
    contours = [c for c in contours if len(c) >= 4]

    def area(c: np.ndarray) -> float:
        return 0.5 * abs(float(np.dot(c[:-1, 0], c[1:, 1]) - np.dot(c[1:, 0], c[:-1, 1])))

    contours.sort(key=area, reverse=True)
    # surface z of the walkable cell nearest to each vertex
    _, nearest = ndimage.distance_transform_edt(~mask, return_indices=True)
    surface_z = region.surface_z_m(graph)
    rings = []
    for contour in contours:
        cells = np.clip(np.round(contour - 1.0).astype(np.int64), 0, np.array(mask.shape) - 1)
        ni, nj = nearest[0][cells[:, 0], cells[:, 1]], nearest[1][cells[:, 0], cells[:, 1]]
        z = surface_z[ni, nj].astype(np.float64)
        xy = raster.origin_xy_m + (contour - 1.0 + 0.5 + np.array(region.offset_ij)) * raster.cell_m
        rings.append(np.column_stack([xy, z]))
    return rings


class _Pending:
    """The file lxml's ``xmlfile`` writes to: it keeps the bytes until :meth:`take` hands them out."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []

    def write(self, data: bytes) -> None:
        self._parts.append(bytes(data))

    def take(self) -> bytes:
        data = b"".join(self._parts)
        self._parts.clear()
        return data


def _q(tag: str, ns: str = CORE_NS) -> str:
    return f"{{{ns}}}{tag}"


def indoorgml_chunks(
    graph: NavGraph, to_output: ToOutput, *, srs_name: str, name: str = "building", min_area_m2: float = 0.25
) -> Iterator[bytes]:
    """The IndoorGML 1.0 core document (UTF-8 XML) of a building's walkable space, in pieces.

    Each piece is the XML of one feature (a cell, a state, a transition, an inter-layer connection) with
    the tags that open or close around it; only the graph-sized arrays (regions, centroids, transitions) are
    held while writing. ``b"".join`` of the pieces is :func:`indoorgml_document`.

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

    Yields
    ------
    bytes
        Consecutive pieces of the document.
    """
    regions, node_region = cell_regions(graph, min_area_m2)
    dual = _dual_graph(graph, regions, node_region)
    pending = _Pending()
    # each feature is serialised on its own, so it repeats the namespace declarations (valid, a little longer)
    with etree.xmlfile(pending, encoding="UTF-8") as xf:
        out = _Stream(xf, pending)
        xf.write_declaration()
        with xf.element(_q("IndoorFeatures"), {_GML_ID: "IF1"}, nsmap=_NSMAP):
            bounded_by = _bounded_by(to_output(np.vstack([dual.centroids, graph.node_xyz])), srs_name)
            yield out.piece(_gml(None, "name", name), bounded_by)
            with (
                xf.element(_q("primalSpaceFeatures")),
                xf.element(_q("PrimalSpaceFeatures"), {_GML_ID: "PS1"}),
            ):
                for index, region in enumerate(regions):
                    yield out.piece(_cell_space(graph, region, index, to_output, srs_name))
            with xf.element(_q("MultiLayeredGraph"), {_GML_ID: "MLG1"}):
                with xf.element(_q("spaceLayers"), {_GML_ID: "SLS1"}):
                    for storey in np.unique(dual.storey_of).tolist():
                        yield from _space_layer(out, dual, storey, to_output, srs_name)
                between = np.flatnonzero(~dual.same_storey)
                if between.size:
                    with xf.element(_q("interEdges"), {_GML_ID: "IE1"}):
                        for t in between.tolist():
                            yield out.piece(_inter_layer_connection(t, dual.pairs[t], dual.storey_of))
    yield pending.take()


@dataclass(frozen=True)
class _Stream:
    """lxml's incremental writer and the file it writes to, handed out a piece at a time."""

    xf: etree._IncrementalFileWriter
    pending: _Pending

    def piece(self, *elements: etree._Element) -> bytes:
        """Write ``elements`` and take all that was written since the last piece."""
        self.xf.write(*elements, pretty_print=True)
        return self.pending.take()


@dataclass(frozen=True)
class _DualGraph:
    """The dual space of the regions: a state per region, a transition per pair of regions joined by edges."""

    centroids: np.ndarray
    """(k, 3) float64, the walkable centroid of each region in the local frame [m]."""
    storey_of: np.ndarray
    """(k,) int64, each region's storey."""
    pairs: np.ndarray
    """(t, 2) int64, the regions each transition joins, lower index first, in sorted order."""
    bends: np.ndarray
    """(t, 3) float64, mean crossing point of each transition's graph edges in the local frame [m]."""
    same_storey: np.ndarray
    """(t,) bool, the transition joins two regions of one storey (otherwise an inter-layer connection)."""
    state_start: np.ndarray
    """(k + 1,) int64, where each state's transitions start in :attr:`state_transitions` (CSR)."""
    state_transitions: np.ndarray
    """The same-storey transitions of each state, in transition order."""

    def transitions_of(self, state: int) -> np.ndarray:
        """The same-storey transitions of region ``state``."""
        return self.state_transitions[self.state_start[state] : self.state_start[state + 1]]

    def on_storey(self, storey: int) -> np.ndarray:
        """(t,) bool, the transitions between two regions of ``storey``."""
        if not len(self.pairs):
            return self.same_storey
        return self.same_storey & (self.storey_of[self.pairs[:, 0]] == storey)


def _dual_graph(graph: NavGraph, regions: list[Region], node_region: np.ndarray) -> _DualGraph:
    """The states and transitions of ``regions`` (:func:`cell_regions`, with each node's region)."""
    centroids = np.zeros((len(regions), 3))
    for index, region in enumerate(regions):
        raster = graph.clearance_rasters[region.layer]
        centroids[index, :2] = raster.origin_xy_m + (region.cells_ij().mean(axis=0) + 0.5) * raster.cell_m
        centroids[index, 2] = float(np.mean(region.surface_z_m(graph)[region.mask]))
    storey_of = np.array([r.storey for r in regions], dtype=np.int64)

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
    same = storey_of[pairs[:, 0]] == storey_of[pairs[:, 1]] if len(pairs) else np.zeros(0, bool)
    # the transitions of each state, in transition order (CSR over the pairs' ends)
    ends = pairs[same].ravel()
    transitions = np.repeat(np.flatnonzero(same), 2)
    order = np.argsort(ends, kind="stable")
    return _DualGraph(
        centroids=centroids,
        storey_of=storey_of,
        pairs=pairs,
        bends=bends,
        same_storey=same,
        state_start=np.searchsorted(ends[order], np.arange(len(regions) + 1)),
        state_transitions=transitions[order],
    )


def _bounded_by(xyz: np.ndarray, srs_name: str) -> etree._Element:
    """The ``gml:boundedBy`` envelope of ``xyz`` ((k, 3), output CRS)."""
    bounded_by = _gml(None, "boundedBy")
    envelope = _gml(bounded_by, "Envelope", srsName=srs_name, srsDimension="3")
    _gml(envelope, "lowerCorner", _positions(xyz.min(axis=0)))
    _gml(envelope, "upperCorner", _positions(xyz.max(axis=0)))
    return bounded_by


def _space_layer(
    out: _Stream, dual: _DualGraph, storey: int, to_output: ToOutput, srs_name: str
) -> Iterator[bytes]:
    """The ``SpaceLayer`` of ``storey``: its states, then its transitions, a piece each."""
    xf = out.xf
    with (
        xf.element(_q("spaceLayerMember")),
        xf.element(_q("SpaceLayer"), {_GML_ID: f"SL{storey}"}),
    ):
        layer_name = _gml(None, "name", f"storey {storey}")
        usage, layer_class = _el(None, "usage"), _el(None, "class")
        usage.text, layer_class.text = "walkable space", "TOPOGRAPHIC"
        xf.write(layer_name, usage, layer_class, pretty_print=True)
        with xf.element(_q("nodes"), {_GML_ID: f"N{storey}"}):
            for index in np.flatnonzero(dual.storey_of == storey).tolist():
                xyz = to_output(dual.centroids[index][None])
                yield out.piece(_state(index, dual.transitions_of(index), xyz, srs_name))
        with xf.element(_q("edges"), {_GML_ID: f"E{storey}"}):
            for t in np.flatnonzero(dual.on_storey(storey)).tolist():
                p, q = dual.pairs[t]
                line = to_output(np.vstack([dual.centroids[p], dual.bends[t], dual.centroids[q]]))
                yield out.piece(_transition(t, dual.pairs[t], line, srs_name))


def _cell_space(
    graph: NavGraph, region: Region, index: int, to_output: ToOutput, srs_name: str
) -> etree._Element:
    kind = "floor" if graph.clearance_rasters[region.layer].kind == NODE_FLOOR else "stair"
    member = _el(None, "cellSpaceMember")
    cell = _el(member, "CellSpace", gml_id=f"C{index}")
    _gml(cell, "description", f"{kind} of storey {region.storey}, graph layer {region.layer}")
    _gml(cell, "name", f"{kind} {region.storey}.{index}")
    polygon = _gml(
        _el(cell, "Geometry2D"), "Polygon", gml_id=f"C{index}_G", srsName=srs_name, srsDimension="3"
    )
    for ring_index, ring in enumerate(_rings(graph, region)):
        holder = _gml(polygon, "exterior" if ring_index == 0 else "interior")
        _gml(_gml(holder, "LinearRing"), "posList", _positions(to_output(ring)))
    _el(cell, "duality", href=f"#S{index}")
    return member


def _state(index: int, transitions: np.ndarray, xyz: np.ndarray, srs_name: str) -> etree._Element:
    member = _el(None, "stateMember")
    state = _el(member, "State", gml_id=f"S{index}")
    _el(state, "duality", href=f"#C{index}")
    for t in transitions.tolist():
        _el(state, "connects", href=f"#T{t}")
    point = _gml(_el(state, "geometry"), "Point", gml_id=f"S{index}_G", srsName=srs_name, srsDimension="3")
    _gml(point, "pos", _positions(xyz))
    return member


def _transition(t: int, ends: np.ndarray, line: np.ndarray, srs_name: str) -> etree._Element:
    member = _el(None, "transitionMember")
    transition = _el(member, "Transition", gml_id=f"T{t}")
    _el(transition, "weight").text = f"{float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()):.3f}"
    for end in ends.tolist():
        _el(transition, "connects", href=f"#S{end}")
    curve = _gml(
        _el(transition, "geometry"), "LineString", gml_id=f"T{t}_G", srsName=srs_name, srsDimension="3"
    )
    _gml(curve, "posList", _positions(line))
    return member


def _inter_layer_connection(t: int, ends: np.ndarray, storey_of: np.ndarray) -> etree._Element:
    member = _el(None, "interLayerConnectionMember")
    connection = _el(member, "InterLayerConnection", gml_id=f"ILC{t}")
    _el(connection, "typeOfTopoExpression").text = "other. ADJACENT"
    _el(connection, "comment").text = "walkable connection between storeys (stair flight end)"
    for end in ends.tolist():
        _el(connection, "interConnects", href=f"#S{end}")
    for end in ends.tolist():
        _el(connection, "ConnectedLayers", href=f"#SL{storey_of[end]}")
    return member


def indoorgml_document(
    graph: NavGraph, to_output: ToOutput, *, srs_name: str, name: str = "building", min_area_m2: float = 0.25
) -> bytes:
    """The whole document of :func:`indoorgml_chunks` as one bytes object (files, tests)."""
    return b"".join(indoorgml_chunks(graph, to_output, srs_name=srs_name, name=name, min_area_m2=min_area_m2))

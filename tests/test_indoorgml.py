"""IndoorGML 1.0 export: cells, states and transitions of a hand-built two-storey graph, schema-valid."""

from __future__ import annotations

import dataclasses
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import xmlschema
from lxml import etree

from app.graph.types import NODE_FLOOR, NODE_STAIR, ClearanceRaster, NavGraph, assemble_graph
from app.outputs.indoorgml import CORE_NS, GML_NS, indoorgml_chunks, indoorgml_document

SCHEMA_PATH = Path(__file__).parent / "data/schemas/net/opengis/indoorgml/core/v_1_0/indoorgmlcore.xsd"
NS = {"c": CORE_NS, "gml": GML_NS, "xlink": "http://www.w3.org/1999/xlink"}
CELL_M = 0.1


@pytest.fixture(scope="module")
def schema() -> xmlschema.XMLSchema:
    return xmlschema.XMLSchema(str(SCHEMA_PATH), allow="local")  # never fetch anything


def _raster(storey: int, kind: int, x0: float, nx: int, ny: int, z: np.ndarray) -> ClearanceRaster:
    return ClearanceRaster(
        storey=storey,
        kind=kind,
        origin_xy_m=np.array([x0, 0.0]),
        cell_m=CELL_M,
        clearance_m=np.full((nx, ny), 0.4, np.float32),
        surface_z_m=np.broadcast_to(z, (nx, ny)).astype(np.float32),
        headroom_m=np.full((nx, ny), 2.5, np.float32),
    )


def two_storeys() -> NavGraph:
    """Floor 0 on x 0..2, a flight on x 2..4 rising 0 -> 3 m, floor 1 on x 4..6; one row of nodes along x."""
    rasters = (
        _raster(0, NODE_FLOOR, 0.0, 20, 10, np.zeros(1)),
        _raster(1, NODE_FLOOR, 4.0, 20, 10, np.full(1, 3.0)),
        _raster(0, NODE_STAIR, 2.0, 20, 10, np.linspace(0.075, 2.925, 20)[:, None]),
    )
    x = np.arange(0.05, 6.0, 0.1)
    z = np.clip((x - 2.0) / 2.0 * 3.0, 0.0, 3.0)
    layer = np.where(x < 2.0, 0, np.where(x < 4.0, 2, 1))
    n = x.size
    return assemble_graph(
        node_xyz=np.column_stack([x, np.full(n, 0.55), z]),
        node_storey=np.where(layer == 1, 1, 0).astype(np.int16),
        node_kind=np.where(layer == 2, NODE_STAIR, NODE_FLOOR).astype(np.int8),
        node_size_m=np.full(n, 0.1, np.float32),
        node_clearance_m=np.full(n, 0.4, np.float32),
        node_headroom_m=np.full(n, 2.5, np.float32),
        node_layer=layer.astype(np.int16),
        pair_a=np.arange(n - 1),
        pair_b=np.arange(1, n),
        max_step_m=0.5,
        clearance_rasters=rasters,
        leaf_size_m=CELL_M,
    )


def test_export_of_two_storeys_is_schema_valid_with_one_cell_per_region(schema) -> None:
    document = indoorgml_document(
        two_storeys(), lambda xyz: xyz + [1000.0, 2000.0, 0.0], srs_name="EPSG:28992"
    )
    schema.validate(document)
    root = etree.fromstring(document)
    cells = root.findall(".//c:CellSpace", NS)
    assert len(cells) == 3
    assert len(root.findall(".//c:SpaceLayer", NS)) == 2
    # floor 0 <-> flight inside storey 0; flight <-> floor 1 crosses storeys
    (transition,) = root.findall(".//c:Transition", NS)
    assert len(root.findall(".//c:InterLayerConnection", NS)) == 1
    ends = {e.get(f"{{{NS['xlink']}}}href") for e in transition.findall("c:connects", NS)}
    cell_names = {c.get(f"{{{GML_NS}}}id"): c.findtext("gml:name", namespaces=NS) for c in cells}
    assert {cell_names["C" + end.removeprefix("#S")].split()[0] for end in ends} == {"floor", "stair"}
    # states sit at their cells' centroids, in the output CRS
    positions = [np.array(p.text.split(), float) for p in root.findall(".//c:State//gml:pos", NS)]
    assert sorted(round(p[0] - 1000.0, 2) for p in positions) == [1.0, 3.0, 5.0]


def test_cell_polygon_outlines_the_walkable_cells(schema) -> None:
    root = etree.fromstring(indoorgml_document(two_storeys(), lambda xyz: xyz, srs_name="local"))
    ring = root.find(".//c:CellSpace[@gml:id='C0']//gml:exterior//gml:posList", NS)
    xyz = np.array(ring.text.split(), float).reshape(-1, 3)
    np.testing.assert_allclose(xyz[0], xyz[-1])
    assert xyz[:, 0].min() == pytest.approx(0.0, abs=CELL_M) and xyz[:, 0].max() == pytest.approx(
        2.0, abs=CELL_M
    )
    assert xyz[:, 1].max() == pytest.approx(1.0, abs=CELL_M)
    np.testing.assert_allclose(xyz[:, 2], 0.0)


def test_the_validator_rejects_a_transition_with_one_end(schema) -> None:
    root = etree.fromstring(indoorgml_document(two_storeys(), lambda xyz: xyz, srs_name="local"))
    transition = root.find(".//c:Transition", NS)
    transition.remove(transition.find("c:connects", NS))
    assert not schema.is_valid(etree.tostring(root))


def many_rooms(count: int) -> NavGraph:
    """``count`` walkable strips of 2 x 10 cells on one floor, a wall cell between neighbours, one node in
    each and an edge through every wall: ``count`` cells and ``count - 1`` transitions."""
    clearance = np.zeros((3 * count, 10), np.float32)
    clearance[np.arange(3 * count) % 3 != 2] = 0.4
    raster = _raster(0, NODE_FLOOR, 0.0, 3 * count, 10, np.zeros(1))
    raster = dataclasses.replace(raster, clearance_m=clearance)
    x = (np.arange(count) * 3 + 1.0) * CELL_M
    return assemble_graph(
        node_xyz=np.column_stack([x, np.full(count, 0.55), np.zeros(count)]),
        node_storey=np.zeros(count, np.int16),
        node_kind=np.full(count, NODE_FLOOR, np.int8),
        node_size_m=np.full(count, 0.1, np.float32),
        node_clearance_m=np.full(count, 0.4, np.float32),
        node_headroom_m=np.full(count, 2.5, np.float32),
        node_layer=np.zeros(count, np.int16),
        pair_a=np.arange(count - 1),
        pair_b=np.arange(1, count),
        max_step_m=0.5,
        clearance_rasters=(raster,),
        leaf_size_m=CELL_M,
    )


def test_a_document_of_many_cells_is_schema_valid(schema) -> None:
    document = indoorgml_document(many_rooms(50), lambda xyz: xyz, srs_name="local", min_area_m2=0.01)
    schema.validate(document)
    root = etree.fromstring(document)
    assert len(root.findall(".//c:CellSpace", NS)) == 50 and len(root.findall(".//c:Transition", NS)) == 49


@pytest.mark.slow  # 600 cells under tracemalloc
def test_the_document_streams_one_feature_at_a_time_in_bounded_memory() -> None:
    large = many_rooms(600)
    tracemalloc.start()
    try:
        total, largest = 0, 0
        for chunk in indoorgml_chunks(large, lambda xyz: xyz, srs_name="local", min_area_m2=0.01):
            total, largest = total + len(chunk), max(largest, len(chunk))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert total > 900_000  # 600 cells, states and transitions
    assert largest < 5_000  # one feature per piece
    # raster-sized work arrays only: a document made whole (as bytes) would alone take `total`
    assert peak < total / 2, (peak, total)

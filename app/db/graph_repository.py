"""Repository functions of the navigation graph: writing and loading graph_nodes, graph_edges and
graph_layers (the API's GeoJSON of the graph and its counts are read in :mod:`app.db.feature_repository`).

Nodes and edges are bulk-written with binary COPY (:mod:`app.db.copy`) into per-building partitions that
:func:`app.db.repository.save_building` swaps in (:mod:`app.db.partitions`); the per-layer clearance rasters
the router smooths paths on are stored as raw little-endian float32 arrays in ``graph_layers``. All
coordinates are in the building's local octree frame (SRID 0).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import numpy as np
import psycopg
from sqlalchemy import Connection

from app.db.connection import transaction
from app.db.copy import FLOAT4, FLOAT8, INT2, INT4, INT8, CopyColumn, ewkb_diagonals
from app.db.partitions import Partition
from app.errors import NotFound
from app.graph.types import (
    EDGE_FLOOR,
    EDGE_STAIR,
    EDGE_TRANSITION,
    NODE_FLOOR,
    NODE_STAIR,
    ClearanceRaster,
    NavGraph,
)

NODE_KIND_NAMES = {NODE_FLOOR: "floor", NODE_STAIR: "stair"}
EDGE_KIND_NAMES = {EDGE_FLOOR: "floor", EDGE_STAIR: "stair", EDGE_TRANSITION: "transition"}

_EWKB_POINT_Z = 0x80000001  # Point type with the EWKB "has Z" flag; no SRID flag: SRID 0
EWKB_POINT_DTYPE = np.dtype([("byte_order", "u1"), ("type", "<u4"), ("xyz", "<f8", (3,))])
"""Little-endian EWKB of a Point Z (fixed width, so one numpy structured array is the COPY field)."""

_RASTER_DTYPE = np.dtype("<f4")


def _cursor(connection: Connection | psycopg.Connection[Any]) -> psycopg.Cursor[Any]:
    """A psycopg cursor on the same connection (and transaction) as ``connection``."""
    if isinstance(connection, psycopg.Connection):
        return connection.cursor()
    driver = connection.connection.driver_connection
    assert driver is not None
    return driver.cursor()


def ewkb_points(xyz: np.ndarray) -> np.ndarray:
    """EWKB Point Z of each row of ``xyz`` ((n, 3) float) as (n,) :data:`EWKB_POINT_DTYPE`."""
    points = np.empty(xyz.shape[0], dtype=EWKB_POINT_DTYPE)
    points["byte_order"] = 1
    points["type"] = _EWKB_POINT_Z
    points["xyz"] = xyz
    return points


def _text(names: dict[int, str], codes: np.ndarray, code: int) -> np.ndarray:
    """A fixed-width bytes column of one kind name (binary COPY of text is its raw bytes)."""
    word = names[code].encode()
    return np.full(int((codes == code).sum()), word, dtype=f"S{len(word)}")


def graph_batches(
    building_id: int, graph: NavGraph
) -> tuple[list[list[CopyColumn]], list[list[CopyColumn]]]:
    """Binary COPY batches of the graph's nodes and of its edges (one batch per kind), for ``copy_binary``."""
    node_batches, edge_batches = [], []
    for code in NODE_KIND_NAMES:
        pick = graph.node_kind == code
        if not pick.any():
            continue
        node_batches.append(
            [
                CopyColumn("building_id", np.full(int(pick.sum()), building_id, dtype=INT8)),
                CopyColumn("id", np.flatnonzero(pick).astype(INT4)),
                CopyColumn("geom", ewkb_points(graph.node_xyz[pick])),
                CopyColumn("storey", graph.node_storey[pick].astype(INT2)),
                CopyColumn("kind", _text(NODE_KIND_NAMES, graph.node_kind, code)),
                CopyColumn("clearance_m", graph.node_clearance_m[pick].astype(FLOAT4)),
                CopyColumn("headroom_m", graph.node_headroom_m[pick].astype(FLOAT4)),
                CopyColumn("size_m", graph.node_size_m[pick].astype(FLOAT4)),
                CopyColumn("layer", graph.node_layer[pick].astype(INT2)),
            ]
        )
    for code in EDGE_KIND_NAMES:
        pick = graph.edge_kind == code
        if not pick.any():
            continue
        src, dst = graph.edge_src[pick], graph.edge_dst[pick]
        edge_batches.append(
            [
                CopyColumn("building_id", np.full(src.shape[0], building_id, dtype=INT8)),
                CopyColumn("src", src.astype(INT4)),
                CopyColumn("dst", dst.astype(INT4)),
                CopyColumn("geom", ewkb_diagonals(graph.node_xyz[src], graph.node_xyz[dst])),
                CopyColumn("length_m", graph.edge_length_m[pick].astype(FLOAT4)),
                CopyColumn("kind", _text(EDGE_KIND_NAMES, graph.edge_kind, code)),
                CopyColumn("step_m", graph.edge_step_m[pick].astype(FLOAT4)),
                CopyColumn("clearance_m", graph.edge_clearance_m[pick].astype(FLOAT4)),
                CopyColumn("headroom_m", graph.edge_headroom_m[pick].astype(FLOAT4)),
            ]
        )
    return node_batches, edge_batches


def graph_partitions(building_id: int, graph: NavGraph) -> list[Partition]:
    """The partitions ``graph_nodes_<building_id>`` and ``graph_edges_<building_id>`` of ``graph``, for
    :func:`app.db.partitions.stage`.

    Their primary keys are their only indexes: nothing queries a graph by its geometry, and a building's
    graph is in its own local frame, so a spatial query means one building's partition (tens of thousands
    of rows, read in milliseconds).
    """
    node_batches, edge_batches = graph_batches(building_id, graph)
    return [
        Partition(
            like=table,
            parent=table,
            name=f"{table}_{building_id}",
            values={"building_id": building_id},
            batches=batches,
            primary_key=key,
        )
        for table, batches, key in (
            ("graph_nodes", node_batches, ("building_id", "id")),
            ("graph_edges", edge_batches, ("building_id", "src", "dst")),
        )
    ]


def replace_layers(connection: Connection, building_id: int, graph: NavGraph) -> int:
    """Replace the clearance rasters (``graph_layers`` rows) of ``building_id`` by ``graph``'s, inside the
    caller's transaction; returns the rows written."""
    layer_rows = [
        (
            building_id,
            index,
            raster.storey,
            NODE_KIND_NAMES[raster.kind],
            float(raster.origin_xy_m[0]),
            float(raster.origin_xy_m[1]),
            raster.cell_m,
            raster.shape[0],
            raster.shape[1],
            *(
                np.ascontiguousarray(getattr(raster, name), dtype=_RASTER_DTYPE).tobytes()
                for name in ("clearance_m", "surface_z_m", "headroom_m")
            ),
        )
        for index, raster in enumerate(graph.clearance_rasters)
    ]
    with _cursor(connection) as cursor:
        cursor.execute("DELETE FROM octonav.graph_layers WHERE building_id = %s", (building_id,))
        cursor.executemany(
            "INSERT INTO octonav.graph_layers (building_id, layer, storey, kind, origin_x, origin_y, cell_m,"
            " nx, ny,"
            " clearance_m, surface_z_m, headroom_m) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
            layer_rows,
        )
    return len(layer_rows)


def building_frame(url: str, building_id: int) -> tuple[tuple[float, float, float], float, datetime]:
    """Input coordinates of the local origin, rotation about z [deg] and ``updated_at`` of a building.

    ``updated_at`` changes whenever the building is saved again, so it versions the stored graph.

    Raises
    ------
    NotFound
        If the building does not exist.
    DatabaseUnavailable
        If the database cannot be reached.
    """
    with transaction(url) as connection, _cursor(connection) as cursor:
        row = cursor.execute(
            "SELECT origin_x, origin_y, origin_z, rotation_deg, updated_at FROM octonav.buildings"
            " WHERE id = %s",
            (building_id,),
        ).fetchone()
    if row is None:
        raise NotFound(f"no building with id {building_id}")
    x, y, z, rotation_deg, updated_at = row
    return (float(x), float(y), float(z)), float(rotation_deg), updated_at


def _kind_case(column: str, names: dict[int, str]) -> str:
    """SQL mapping a kind name column to its int2 code (so the COPY rows stay fixed-width)."""
    whens = " ".join(f"WHEN '{name}' THEN {code}" for code, name in names.items())
    return f"(CASE {column} {whens} END)::int2"


def _copy_out(
    cursor: psycopg.Cursor[Any], select: str, params: tuple[Any, ...], fields: list[tuple[str, np.dtype]]
) -> np.ndarray:
    """Rows of ``select`` via binary COPY as one numpy structured array with ``fields`` (no per-row Python).

    Every selected column must be NOT NULL and fixed-width, in ``fields``' big-endian binary send formats
    (the layout :mod:`app.db.copy` writes); the format is checked against the field counts and lengths.
    """
    data = bytearray()
    with cursor.copy(f"COPY ({select}) TO STDOUT (FORMAT binary)", params) as copy:
        for block in copy:
            data += block
    extension = int.from_bytes(data[15:19], "big")
    body = memoryview(data)[19 + extension : len(data) - 2]
    layout: list[tuple[str, np.dtype]] = [("field_count", INT2)]
    for name, dtype in fields:
        layout += [(f"{name}_bytes", INT4), (name, dtype)]
    rows = np.frombuffer(body, dtype=np.dtype(layout))
    ok = np.all(rows["field_count"] == len(fields)) and all(
        np.all(rows[f"{name}_bytes"] == np.dtype(dtype).itemsize) for name, dtype in fields
    )
    assert ok, f"unexpected binary COPY layout for {select}"
    return rows


_NODE_FIELDS: list[tuple[str, np.dtype]] = [
    ("x", FLOAT8), ("y", FLOAT8), ("z", FLOAT8), ("storey", INT2), ("kind", INT2),
    ("clearance_m", FLOAT4), ("headroom_m", FLOAT4), ("size_m", FLOAT4), ("layer", INT2),
]  # fmt: skip
_EDGE_FIELDS: list[tuple[str, np.dtype]] = [
    ("src", INT4), ("dst", INT4), ("length_m", FLOAT4), ("kind", INT2),
    ("step_m", FLOAT4), ("clearance_m", FLOAT4), ("headroom_m", FLOAT4),
]  # fmt: skip


def load_graph(url: str, building_id: int) -> NavGraph:
    """The stored graph of ``building_id`` (as written by :func:`app.db.repository.save_building`).

    Nodes and edges are read by binary COPY straight into numpy (a 42 k-node graph in a fraction of a
    second, where row fetching took seconds).

    Raises
    ------
    NotFound
        If the building does not exist or has no graph.
    DatabaseUnavailable
        If the database cannot be reached.
    """
    with transaction(url) as connection, _cursor(connection) as cursor:
        leaf = cursor.execute(
            "SELECT leaf_size_m FROM octonav.buildings WHERE id = %s", (building_id,)
        ).fetchone()
        if leaf is None:
            raise NotFound(f"no building with id {building_id}")
        nodes = _copy_out(
            cursor,
            "SELECT ST_X(geom), ST_Y(geom), ST_Z(geom), storey, "
            f"{_kind_case('kind', NODE_KIND_NAMES)}, clearance_m, headroom_m, size_m, layer"
            " FROM octonav.graph_nodes WHERE building_id = %s ORDER BY id",
            (building_id,),
            _NODE_FIELDS,
        )
        edges = _copy_out(
            cursor,
            f"SELECT src, dst, length_m, {_kind_case('kind', EDGE_KIND_NAMES)}, step_m, clearance_m,"
            " headroom_m FROM octonav.graph_edges WHERE building_id = %s ORDER BY src, dst",
            (building_id,),
            _EDGE_FIELDS,
        )
        layers = cursor.execute(
            "SELECT storey, kind, origin_x, origin_y, cell_m, nx, ny, clearance_m, surface_z_m, headroom_m"
            " FROM octonav.graph_layers WHERE building_id = %s ORDER BY layer",
            (building_id,),
        ).fetchall()
    if len(nodes) == 0:
        raise NotFound(f"building {building_id} has no navigation graph; process it again")
    node_kind = {name: code for code, name in NODE_KIND_NAMES.items()}
    rasters = tuple(
        ClearanceRaster(
            storey=int(storey),
            kind=node_kind[kind],
            origin_xy_m=np.array([ox, oy]),
            cell_m=float(cell),
            **{
                name: np.frombuffer(blob, dtype=_RASTER_DTYPE).astype(np.float32).reshape(nx, ny)
                for name, blob in zip(("clearance_m", "surface_z_m", "headroom_m"), blobs, strict=True)
            },
        )
        for storey, kind, ox, oy, cell, nx, ny, *blobs in layers
    )
    return NavGraph(
        node_xyz=np.column_stack([nodes["x"], nodes["y"], nodes["z"]]).astype(np.float64).reshape(-1, 3),
        node_storey=nodes["storey"].astype(np.int16),
        node_kind=nodes["kind"].astype(np.int8),
        node_size_m=nodes["size_m"].astype(np.float32),
        node_clearance_m=nodes["clearance_m"].astype(np.float32),
        node_headroom_m=nodes["headroom_m"].astype(np.float32),
        node_layer=nodes["layer"].astype(np.int16),
        edge_src=edges["src"].astype(np.int64),
        edge_dst=edges["dst"].astype(np.int64),
        edge_length_m=edges["length_m"].astype(np.float32),
        edge_kind=edges["kind"].astype(np.int8),
        edge_step_m=edges["step_m"].astype(np.float32),
        edge_clearance_m=edges["clearance_m"].astype(np.float32),
        edge_headroom_m=edges["headroom_m"].astype(np.float32),
        clearance_rasters=rasters,
        leaf_size_m=float(leaf[0]),
    )

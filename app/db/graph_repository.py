"""Repository functions of the navigation graph: the only place with SQL for graph_nodes, graph_edges and
graph_layers.

Nodes and edges are bulk-written with binary COPY (:mod:`app.db.copy`); the per-layer clearance rasters the
router smooths paths on are stored as raw little-endian float32 arrays in ``graph_layers``. All coordinates
are in the building's local octree frame (SRID 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import psycopg
from sqlalchemy import Connection

from app.db.connection import transaction
from app.db.copy import FLOAT4, INT2, INT4, INT8, CopyColumn, copy_binary, ewkb_diagonals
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


def copy_graph(connection: Connection | psycopg.Connection[Any], building_id: int, graph: NavGraph) -> int:
    """Replace the graph rows of ``building_id`` by ``graph``, inside the caller's transaction.

    Parameters
    ----------
    connection : SQLAlchemy Connection or psycopg Connection
        An open transaction (e.g. the one that writes the building's leaves), so labels and graph commit
        together.
    building_id : int
    graph : NavGraph

    Returns
    -------
    int
        Rows written (nodes + edges + layers).
    """
    n = graph.n_nodes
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
        for table in ("graph_edges", "graph_nodes", "graph_layers"):
            cursor.execute(f"DELETE FROM octonav.{table} WHERE building_id = %s", (building_id,))
        rows = copy_binary(cursor, "graph_nodes", node_batches) if node_batches else 0
        rows += copy_binary(cursor, "graph_edges", edge_batches) if edge_batches else 0
        cursor.executemany(
            "INSERT INTO octonav.graph_layers (building_id, layer, storey, kind, origin_x, origin_y, cell_m,"
            " nx, ny,"
            " clearance_m, surface_z_m, headroom_m) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
            layer_rows,
        )
    assert rows == n + graph.n_edges
    return rows + len(layer_rows)


def load_graph(url: str, building_id: int) -> NavGraph:
    """The stored graph of ``building_id`` (as written by :func:`copy_graph`).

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
        nodes = cursor.execute(
            "SELECT ST_X(geom), ST_Y(geom), ST_Z(geom), storey, kind, clearance_m, headroom_m, size_m, layer"
            " FROM octonav.graph_nodes WHERE building_id = %s ORDER BY id",
            (building_id,),
        ).fetchall()
        edges = cursor.execute(
            "SELECT src, dst, length_m, kind, step_m, clearance_m, headroom_m FROM octonav.graph_edges"
            " WHERE building_id = %s ORDER BY src, dst",
            (building_id,),
        ).fetchall()
        layers = cursor.execute(
            "SELECT storey, kind, origin_x, origin_y, cell_m, nx, ny, clearance_m, surface_z_m, headroom_m"
            " FROM octonav.graph_layers WHERE building_id = %s ORDER BY layer",
            (building_id,),
        ).fetchall()
    if not nodes:
        raise NotFound(f"building {building_id} has no navigation graph; process it again")
    node_cols = list(zip(*nodes, strict=True))
    edge_cols = list(zip(*edges, strict=True)) if edges else [()] * 7
    node_kind = {name: code for code, name in NODE_KIND_NAMES.items()}
    edge_kind = {name: code for code, name in EDGE_KIND_NAMES.items()}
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
        node_xyz=np.column_stack(node_cols[:3]).astype(np.float64).reshape(-1, 3),
        node_storey=np.array(node_cols[3], dtype=np.int16),
        node_kind=np.array([node_kind[k] for k in node_cols[4]], dtype=np.int8),
        node_size_m=np.array(node_cols[7], dtype=np.float32),
        node_clearance_m=np.array(node_cols[5], dtype=np.float32),
        node_headroom_m=np.array(node_cols[6], dtype=np.float32),
        node_layer=np.array(node_cols[8], dtype=np.int16),
        edge_src=np.array(edge_cols[0], dtype=np.int64),
        edge_dst=np.array(edge_cols[1], dtype=np.int64),
        edge_length_m=np.array(edge_cols[2], dtype=np.float32),
        edge_kind=np.array([edge_kind[k] for k in edge_cols[3]], dtype=np.int8),
        edge_step_m=np.array(edge_cols[4], dtype=np.float32),
        edge_clearance_m=np.array(edge_cols[5], dtype=np.float32),
        edge_headroom_m=np.array(edge_cols[6], dtype=np.float32),
        clearance_rasters=rasters,
        leaf_size_m=float(leaf[0]),
    )

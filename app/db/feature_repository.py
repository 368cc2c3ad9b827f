"""Repository functions of the REST API that read a building's leaves and graph as map features.

The caller has checked that the building belongs to its organisation (:mod:`app.db.api_repository`).
Geometries are stored in the building's local frame; the graph is mapped to input coordinates here, in
PostGIS, with the building's :class:`~app.frame.LocalFrame`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from sqlalchemy import JSON, Text, cast, column, func, literal, or_, select, table, tuple_, union_all

from app.db import tables
from app.db.connection import transaction
from app.frame import LocalFrame

#: decimals of GeoJSON coordinates (0.1 mm)
GEOJSON_DIGITS = 4

graph_nodes = table(
    "graph_nodes",
    *(
        column(name)
        for name in (
            "building_id",
            "id",
            "geom",
            "storey",
            "kind",
            "clearance_m",
            "headroom_m",
            "size_m",
            "layer",
        )
    ),
    schema=tables.SCHEMA,
)
graph_edges = table(
    "graph_edges",
    *(
        column(name)
        for name in (
            "building_id",
            "src",
            "dst",
            "geom",
            "length_m",
            "kind",
            "step_m",
            "clearance_m",
            "headroom_m",
        )
    ),
    schema=tables.SCHEMA,
)


def leaves_page(
    url: str,
    building_id: int,
    *,
    occupied: bool,
    leaf_class: int | None,
    storey: int | None,
    footprint_xy: np.ndarray | None,
    z_range: tuple[float, float] | None,
    after: tuple[int, int] | None,
    limit: int,
) -> dict[str, np.ndarray]:
    """One keyset page of a building's leaves (local frame), ordered by ``(level, code)``.

    Parameters
    ----------
    footprint_xy
        (k, 2) float64 local-frame polygon the leaf's footprint must intersect.
    z_range
        Local-frame ``(z_min, z_max)`` the leaf's vertical extent must overlap.
    after
        ``(level, code)`` of the last leaf of the previous page.

    Returns
    -------
    dict of ndarray
        Columns ``level``, ``code``, ``point_count``, ``class``, ``storey`` (-1 for none), ``normal``
        (k, 3) float (NaN for none), ``lo`` and ``hi`` (k, 3) float64 box corners; k <= ``limit``.
    """
    leaves = tables.leaves
    geom = leaves.c.geom
    query = select(
        leaves.c.level,
        leaves.c.code,
        leaves.c.point_count,
        leaves.c["class"],
        func.coalesce(leaves.c.storey, -1),
        leaves.c.nx,
        leaves.c.ny,
        leaves.c.nz,
        func.ST_XMin(geom),
        func.ST_YMin(geom),
        func.ST_ZMin(geom),
        func.ST_XMax(geom),
        func.ST_YMax(geom),
        func.ST_ZMax(geom),
    ).where(leaves.c.building_id == building_id, leaves.c.occupied == occupied)
    if leaf_class is not None:
        query = query.where(leaves.c["class"] == leaf_class)
    if storey is not None:
        query = query.where(leaves.c.storey == storey)
    if footprint_xy is not None:
        area = func.ST_GeomFromText(literal(_polygon_wkt(footprint_xy)), 0)
        # &&& is the operator of the leaves' 3-D BRIN; it compares a 2-D area on x and y only
        box = area
        if z_range is not None:
            lo, hi = np.min(footprint_xy, axis=0).tolist(), np.max(footprint_xy, axis=0).tolist()
            box = func.ST_3DMakeBox(
                func.ST_MakePoint(lo[0], lo[1], z_range[0]), func.ST_MakePoint(hi[0], hi[1], z_range[1])
            )
        query = query.where(geom.op("&&&")(box), func.ST_Intersects(func.ST_Envelope(geom), area))
    if z_range is not None:
        query = query.where(func.ST_ZMax(geom) >= z_range[0], func.ST_ZMin(geom) <= z_range[1])
    if after is not None:
        query = query.where(
            tuple_(leaves.c.level, leaves.c.code) > tuple_(literal(after[0]), literal(after[1]))
        )
    query = query.order_by(leaves.c.level, leaves.c.code).limit(limit)
    with transaction(url) as connection:
        rows = connection.execute(query).all()
    values = np.array(rows, dtype=np.float64).reshape(len(rows), 14)
    return {
        "level": values[:, 0].astype(np.int64),
        "code": np.array([row[1] for row in rows], dtype=np.int64),  # float64 would round 63-bit codes
        "point_count": values[:, 2].astype(np.int64),
        "class": values[:, 3].astype(np.int64),
        "storey": values[:, 4].astype(np.int64),
        "normal": values[:, 5:8],
        "lo": values[:, 8:11],
        "hi": values[:, 11:14],
    }


def _to_input(geom: Any, frame: LocalFrame) -> Any:
    """PostGIS expression of ``geom`` mapped from the local frame to input coordinates (``to_input``)."""
    cos, sin = math.cos(frame.rotation_rad), math.sin(frame.rotation_rad)
    x0, y0, z0 = (float(v) for v in frame.origin)
    return func.ST_Affine(geom, cos, -sin, 0.0, sin, cos, 0.0, 0.0, 0.0, 1.0, x0, y0, z0)


def _features(geometry: Any, element: str, properties: dict[str, Any]) -> Any:
    pairs = [part for key, value in properties.items() for part in (literal(key), value)]
    return func.json_build_object(
        "type",
        "Feature",
        "geometry",
        cast(func.ST_AsGeoJSON(geometry, GEOJSON_DIGITS), JSON),
        "properties",
        func.json_build_object("element", element, *pairs),
    )


def graph_feature_batches(
    url: str, building_id: int, frame: LocalFrame, *, storey: int | None = None, batch: int = 2000
) -> Iterator[list[str]]:
    """A building's graph as GeoJSON Feature texts in input coordinates (via ``frame``), ``batch`` at a
    time: nodes first (by id), then edges (by src, dst).

    Nodes are Point features (``properties.element = "node"``), edges LineString features (``"edge"``);
    with ``storey``, only the nodes of that storey and the edges touching them. PostgreSQL builds the JSON
    and a server-side cursor hands it over in batches, so memory stays bounded whatever the graph's size
    (the whole document of a large building is tens of megabytes).
    """
    node_props = {
        name: graph_nodes.c[name]
        for name in ("id", "kind", "storey", "clearance_m", "headroom_m", "size_m", "layer")
    }
    edge_props = {
        name: graph_edges.c[name]
        for name in ("src", "dst", "kind", "length_m", "step_m", "clearance_m", "headroom_m")
    }
    nodes = select(
        _features(_to_input(graph_nodes.c.geom, frame), "node", node_props).cast(Text).label("feature"),
        literal(0).label("part"),
        graph_nodes.c.id.label("a"),
        literal(0).label("b"),
    ).where(graph_nodes.c.building_id == building_id)
    edges = select(
        _features(_to_input(graph_edges.c.geom, frame), "edge", edge_props).cast(Text).label("feature"),
        literal(1).label("part"),
        graph_edges.c.src.label("a"),
        graph_edges.c.dst.label("b"),
    ).where(graph_edges.c.building_id == building_id)
    if storey is not None:
        nodes = nodes.where(graph_nodes.c.storey == storey)
        on_storey = select(graph_nodes.c.id).where(
            graph_nodes.c.building_id == building_id, graph_nodes.c.storey == storey
        )
        edges = edges.where(or_(graph_edges.c.src.in_(on_storey), graph_edges.c.dst.in_(on_storey)))
    parts = union_all(nodes, edges).subquery()
    query = select(parts.c.feature).order_by(parts.c.part, parts.c.a, parts.c.b)
    with transaction(url) as connection:
        result = connection.execution_options(stream_results=True, yield_per=batch).execute(query)
        for rows in result.partitions():
            yield [str(feature) for (feature,) in rows]


def _polygon_wkt(corners_xy: np.ndarray) -> str:
    """WKT of the closed polygon through ``corners_xy`` ((k, 2) float)."""
    ring = [*np.asarray(corners_xy, np.float64).tolist(), list(corners_xy[0])]
    return "POLYGON((" + ",".join(f"{float(x)!r} {float(y)!r}" for x, y in ring) + "))"

"""Repository functions of the REST API: the buildings, leaves and graph one organisation sees.

API keys live in :mod:`app.db.key_repository`.

Every query is scoped to an organisation: a building of another organisation is reported exactly like a
building that does not exist (:class:`~app.errors.NotFound`), so ids leak nothing across tenants.
Geometries are read in the building's local frame; callers map them to input coordinates with the
building's :class:`~app.pipeline.LocalFrame` (:func:`building_frame`).
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import (
    JSON,
    Text,
    and_,
    cast,
    column,
    delete,
    func,
    literal,
    or_,
    select,
    table,
    tuple_,
    union_all,
)
from sqlalchemy.dialects.postgresql import aggregate_order_by

from app.db import tables
from app.db.connection import transaction
from app.db.key_repository import key_sha256
from app.errors import Conflict, NotFound, Unauthorized
from app.pipeline import LocalFrame

ACTIVE_JOB_STATES = ("queued", "running")
#: decimals of GeoJSON coordinates (0.1 mm)
GEOJSON_DIGITS = 4

_nodes = table(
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
_edges = table(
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


def _owned(building_id: int, organisation: str) -> Any:
    b = tables.buildings
    return and_(b.c.id == building_id, b.c.organisation == organisation)


def _latest_job(building_id_column: Any) -> Any:
    j = tables.jobs
    return (
        select(func.json_build_object("id", j.c.id, "state", j.c.state))
        .where(j.c.building_id == building_id_column)
        .order_by(j.c.id.desc())
        .limit(1)
        .scalar_subquery()
    )


def list_buildings(
    url: str, organisation: str, *, limit: int, after_id: int | None = None
) -> list[dict[str, Any]]:
    """One page of the organisation's buildings in id order, each with its latest job (or None)."""
    b = tables.buildings
    query = select(
        b.c.id,
        b.c.name,
        b.c.status,
        b.c.point_count,
        b.c.source_sha256,
        b.c.created_at,
        b.c.updated_at,
        _latest_job(b.c.id).label("latest_job"),
    ).where(b.c.organisation == organisation)
    if after_id is not None:
        query = query.where(b.c.id > after_id)
    with transaction(url) as connection:
        return [dict(row) for row in connection.execute(query.order_by(b.c.id).limit(limit)).mappings()]


def get_building(url: str, organisation: str, building_id: int) -> dict[str, Any]:
    """The building row with ``graph_node_count``, ``graph_edge_count`` and ``latest_job``.

    Raises
    ------
    NotFound
        No building with this id in the organisation.
    """
    b = tables.buildings
    counts = {
        "graph_node_count": select(func.count()).select_from(_nodes).where(_nodes.c.building_id == b.c.id),
        "graph_edge_count": select(func.count()).select_from(_edges).where(_edges.c.building_id == b.c.id),
    }
    query = select(
        b,
        *(count.scalar_subquery().label(name) for name, count in counts.items()),
        _latest_job(b.c.id).label("latest_job"),
    ).where(_owned(building_id, organisation))
    with transaction(url) as connection:
        row = connection.execute(query).mappings().first()
    if row is None:
        raise NotFound(f"no building with id {building_id}")
    return dict(row)


def building_frame(url: str, organisation: str, building_id: int) -> LocalFrame:
    """The input -> local frame of one of the organisation's buildings.

    Raises
    ------
    NotFound
        No building with this id in the organisation.
    """
    b = tables.buildings
    query = select(b.c.origin_x, b.c.origin_y, b.c.origin_z, b.c.rotation_deg).where(
        _owned(building_id, organisation)
    )
    with transaction(url) as connection:
        row = connection.execute(query).first()
    if row is None:
        raise NotFound(f"no building with id {building_id}")
    return LocalFrame.from_degrees(row[:3], row[3])


def route_building(url: str, key: str, building_id: int) -> tuple[LocalFrame, datetime]:
    """The frame and ``updated_at`` of a building the unrevoked ``key`` may see, in one query.

    A route request needs the caller's organisation, the building's ownership, its frame and the version of
    its stored graph (``updated_at``): one statement joins them, so a request costs one round trip.

    Raises
    ------
    Unauthorized
        The key is unknown or revoked.
    NotFound
        No building with this id in the key's organisation.
    """
    keys, b = tables.api_keys, tables.buildings
    joined = keys.outerjoin(b, and_(b.c.id == building_id, b.c.organisation == keys.c.organisation))
    query = (
        select(b.c.id, b.c.origin_x, b.c.origin_y, b.c.origin_z, b.c.rotation_deg, b.c.updated_at)
        .select_from(joined)
        .where(keys.c.key_sha256 == key_sha256(key), keys.c.revoked_at.is_(None))
    )
    with transaction(url) as connection:
        row = connection.execute(query).first()
    if row is None:
        raise Unauthorized("invalid or revoked API key")
    if row[0] is None:
        raise NotFound(f"no building with id {building_id}")
    frame = LocalFrame.from_degrees(row[1:4], row[4])
    return frame, row[5]


def delete_building(url: str, organisation: str, building_id: int) -> None:
    """Delete one of the organisation's buildings with all its rows (leaves, storeys, stairs, graph).

    Raises
    ------
    NotFound
        No building with this id in the organisation.
    Conflict
        A job of this building is still queued or running.
    """
    j = tables.jobs
    active = select(j.c.id).where(j.c.building_id == building_id, j.c.state.in_(ACTIVE_JOB_STATES))
    with transaction(url) as connection:
        owned = connection.execute(
            select(tables.buildings.c.id).where(_owned(building_id, organisation)).with_for_update()
        ).first()
        if owned is None:
            raise NotFound(f"no building with id {building_id}")
        job = connection.execute(active.limit(1)).scalar_one_or_none()
        if job is not None:
            raise Conflict(
                f"building {building_id} is being processed by job {job}; delete it when it is done"
            )
        connection.execute(delete(tables.buildings).where(tables.buildings.c.id == building_id))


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
        query = query.where(geom.op("&&")(area), func.ST_Intersects(func.ST_Envelope(geom), area))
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


def graph_geojson(url: str, building_id: int, frame: LocalFrame, *, storey: int | None = None) -> str:
    """A building's graph as one GeoJSON FeatureCollection text, in input coordinates (via ``frame``).

    Nodes are Point features (``properties.element = "node"``), edges LineString features (``"edge"``);
    with ``storey``, only the nodes of that storey and the edges touching them. The JSON is built by
    PostgreSQL, so a graph of 100 000 edges never becomes Python objects.
    """
    node_props = {
        name: _nodes.c[name]
        for name in ("id", "kind", "storey", "clearance_m", "headroom_m", "size_m", "layer")
    }
    edge_props = {
        name: _edges.c[name]
        for name in ("src", "dst", "kind", "length_m", "step_m", "clearance_m", "headroom_m")
    }
    nodes = select(
        _features(_to_input(_nodes.c.geom, frame), "node", node_props).label("feature"),
        literal(0).label("part"),
        _nodes.c.id.label("a"),
        literal(0).label("b"),
    ).where(_nodes.c.building_id == building_id)
    edges = select(
        _features(_to_input(_edges.c.geom, frame), "edge", edge_props).label("feature"),
        literal(1).label("part"),
        _edges.c.src.label("a"),
        _edges.c.dst.label("b"),
    ).where(_edges.c.building_id == building_id)
    if storey is not None:
        nodes = nodes.where(_nodes.c.storey == storey)
        on_storey = select(_nodes.c.id).where(_nodes.c.building_id == building_id, _nodes.c.storey == storey)
        edges = edges.where(or_(_edges.c.src.in_(on_storey), _edges.c.dst.in_(on_storey)))
    parts = union_all(nodes, edges).subquery()
    collection = select(
        func.json_build_object(
            "type",
            "FeatureCollection",
            "features",
            func.coalesce(
                func.json_agg(aggregate_order_by(parts.c.feature, parts.c.part, parts.c.a, parts.c.b)),
                cast(literal("[]"), JSON),
            ),
        ).cast(Text)
    )
    with transaction(url) as connection:
        return str(connection.execute(collection).scalar_one())


def _polygon_wkt(corners_xy: np.ndarray) -> str:
    """WKT of the closed polygon through ``corners_xy`` ((k, 2) float)."""
    ring = [*np.asarray(corners_xy, np.float64).tolist(), list(corners_xy[0])]
    return "POLYGON((" + ",".join(f"{float(x)!r} {float(y)!r}" for x, y in ring) + "))"

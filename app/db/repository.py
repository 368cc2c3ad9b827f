"""Repository functions: the only place with SQL for buildings and their leaves, storeys and stairs.

Every function takes a libpq or SQLAlchemy URL (see :mod:`app.db.settings`); engines are cached per URL.
"""

from __future__ import annotations

import json
import secrets
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from psycopg import sql
from sqlalchemy import Connection, bindparam, delete, func, insert, select, text
from sqlalchemy.dialects.postgresql import insert as pg_insert

from app.db import partitions, tables
from app.db.connection import driver_cursor, transaction
from app.db.copy import INT8, CopyColumn, copy_binary, leaf_batches
from app.db.graph_repository import graph_batches, graph_partitions, replace_layers
from app.db.partitions import Partition, Staged
from app.errors import NotFound
from app.frame import OctreeFrame
from app.graph.types import NavGraph
from app.octree.types import Octree
from app.timing import BuildContext

_STOREY_COLUMNS = ("number", "floor_z", "ceiling_z", "landing", "area_m2")
_STAIR_COLUMNS = (
    "id",
    "bottom_z",
    "top_z",
    "bottom_storey",
    "top_storey",
    "direction",
    "riser_m",
    "tread_m",
    "width_m",
)


def _json_default(value: Any) -> Any:
    """numpy scalars and arrays in summaries become plain JSON numbers and lists."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _jsonable(value: Mapping[str, Any] | None) -> Any:
    return None if value is None else json.loads(json.dumps(value, default=_json_default))


def _plain(row: Mapping[str, Any], columns: Sequence[str]) -> dict[str, Any]:
    """The known ``columns`` of ``row`` with numpy scalars unwrapped (other keys are ignored)."""
    return {
        name: _json_default(row[name]) if isinstance(row[name], np.generic) else row[name]
        for name in columns
        if name in row
    }


def _expect_shape(name: str, array: np.ndarray | None, shape: tuple[int, ...]) -> None:
    if array is not None and np.shape(array) != shape:
        raise ValueError(f"{name} must have shape {shape} (one row per full leaf), got {np.shape(array)}")


LEAF_PRIMARY_KEY = ("building_id", "occupied", "level", "code")
"""The leaves' primary key (migration 0007: a partitioned table's key holds its partition keys)."""
_LEAF_INDEXES = {
    "geom_idx": sql.SQL("USING brin (geom brin_geometry_inclusion_ops_3d) WITH (pages_per_range = 32)")
}
STAGING_CONNECTIONS = 4
"""Connections that load and index a building's partitions side by side (besides its own transaction):
the four tables load at once, and each table's index builds take the connections its load leaves."""


def _leaf_partitions(building_id: int, batches: list[list[CopyColumn]]) -> list[Partition]:
    """``leaves_<id>_full`` and ``leaves_<id>_empty``, the partitions of ``leaves_<id>`` by ``occupied``.

    Apart, the two load side by side, the empty leaves are indexed while the full ones still load, and
    their two primary keys build in half the time of one over both.
    """
    parent = f"leaves_{building_id}"
    full, empty = batches
    return [
        Partition(
            like="leaves",
            parent=parent,
            name=f"{parent}_{kind}",
            values={"building_id": building_id, "occupied": occupied},
            batches=[batch],
            primary_key=LEAF_PRIMARY_KEY,
            indexes=_LEAF_INDEXES,
            analyze=("geom",),
        )
        for kind, occupied, batch in (("full", True, full), ("empty", False, empty))
    ]


def _swap_in(connection: Connection, building_id: int, staged: list[Staged]) -> list[str]:
    """Replace the building's partitions by the ``staged`` ones, inside the building's transaction; returns
    the retired tables to drop after the commit.

    ``leaves_<id>`` is a new table partitioned by ``occupied`` that the full and empty leaves attach to.
    ``leaves`` has no foreign key (validating it costs more than the whole COPY); a trigger on
    ``buildings`` drops the partitions instead.
    """
    leaves = f"leaves_{building_id}"
    with driver_cursor(connection) as cursor:
        retired = partitions.retire(cursor, "leaves", leaves, staged[0].stamp)
        cursor.execute(
            sql.SQL(
                "CREATE TABLE {} PARTITION OF octonav.leaves FOR VALUES IN ({}) PARTITION BY LIST (occupied)"
            ).format(sql.Identifier("octonav", leaves), sql.Literal(building_id))
        )
        for table in staged:
            retired += partitions.swap_in(cursor, table)
    return retired


class _BuildingIdTaken(Exception):
    """Another save inserted the same file for the same organisation after this one reserved an id."""


def _building_id_for(url: str, organisation: str, source_sha256: str) -> int:
    """The id of the organisation's building of this file, or a fresh id from the sequence (not yet used)."""
    with transaction(url) as connection:
        existing = connection.execute(
            select(tables.buildings.c.id).where(
                tables.buildings.c.organisation == organisation,
                tables.buildings.c.source_sha256 == source_sha256,
            )
        ).scalar()
        if existing is not None:
            return int(existing)
        reserve = text("SELECT nextval(pg_get_serial_sequence('octonav.buildings', 'id'))")
        return int(connection.execute(reserve).scalar_one())


def _footprint_wkt(footprint: Any) -> str | None:
    """WKT of a stair footprint given as WKT or as an (n, 2) ring of local x, y [m]."""
    if footprint is None or isinstance(footprint, str):
        return footprint
    ring = np.asarray(footprint, dtype=np.float64)
    if ring.ndim != 2 or ring.shape[1] < 2 or ring.shape[0] < 3:
        raise ValueError(f"stair footprint must be WKT or an (n >= 3, 2) ring, got shape {ring.shape}")
    ring = ring[:, :2]
    if not np.array_equal(ring[0], ring[-1]):
        ring = np.vstack([ring, ring[:1]])
    return "POLYGON((" + ",".join(f"{x!r} {y!r}" for x, y in ring.tolist()) + "))"


def save_building(
    url: str,
    *,
    name: str,
    organisation: str,
    source_sha256: str,
    point_count: int,
    origin_xyz: Sequence[float],
    rotation_deg: float,
    octree: Octree,
    leaf_class: np.ndarray | None = None,
    leaf_storey: np.ndarray | None = None,
    leaf_normals: np.ndarray | None = None,
    storeys: list[dict[str, Any]] | None = None,
    stairs: list[dict[str, Any]] | None = None,
    summary: dict[str, Any] | None = None,
    srid: int | None = None,
    georeference: dict[str, Any] | None = None,
    graph: NavGraph | None = None,
    ctx: BuildContext | None = None,
) -> int:
    """Store one processed building and its leaves, storeys, stairs and graph in ONE transaction.

    The building is upserted by ``(organisation, source_sha256)``, so saving the same file again replaces
    its rows instead of adding a second building. Leaves and graph are bulk-loaded with binary COPY into
    partitions of their own and indexed on other connections, then swapped in (:mod:`app.db.partitions`).

    Parameters
    ----------
    leaf_class, leaf_storey : (n_full,) integer, optional
        Class code and storey of each full leaf (default 1 = unclassified; storey ``-1`` = none -> NULL).
    leaf_normals : (n_full, 3) float, optional
        Unit normal of each full leaf; rows with a NaN are stored as NULL.
    storeys : list of dict
        Keys ``number``, ``floor_z`` and optionally ``ceiling_z``, ``landing``, ``area_m2``, in input
        coordinates (the summary's records).
    stairs : list of dict
        Keys ``id``, ``bottom_z``, ``top_z`` and optionally ``footprint`` (WKT or (n, 2) ring),
        ``bottom_storey``, ``top_storey``, ``direction``, ``riser_m``, ``tread_m``, ``width_m``, in input
        coordinates.
        Other keys of storey and stair dicts are ignored (they live in ``summary``).
    graph : NavGraph, optional
        The navigation graph; its nodes, edges and clearance rasters replace the building's old ones.
    ctx : BuildContext, optional
        Receives the seconds this transaction spends on its own rows (``db: rows``), then waiting for the
        partitions' COPY (``db: COPY``) and index builds (``db: index``), and swapping them in
        (``db: swap``), and dropping the old partitions after the commit (``db: drop old``); the COPYs and
        builds run meanwhile on other connections.

    Returns
    -------
    int
        The building id.

    Raises
    ------
    ValueError
        If a per-leaf array does not have one row per full leaf.
    DatabaseUnavailable
        If the database cannot be reached. Any failure leaves the database as it was.
    """
    ctx = ctx or BuildContext()
    n_full = len(octree.full)
    _expect_shape("leaf_class", leaf_class, (n_full,))
    _expect_shape("leaf_storey", leaf_storey, (n_full,))
    _expect_shape("leaf_normals", leaf_normals, (n_full, 3))
    values = {
        "name": name,
        "organisation": organisation,
        "source_sha256": source_sha256,
        "status": "ready",
        "point_count": int(point_count),
        **_frame_columns(origin_xyz, rotation_deg, octree.frame),
        "srid": srid,
        "georeference": _jsonable(georeference),
        "summary": _jsonable(summary),
    }
    upsert = _upsert_building(values)
    batches = leaf_batches(
        0, octree, leaf_class=leaf_class, leaf_storey=leaf_storey, leaf_normals=leaf_normals
    )
    # two tries: a second save of the same new file may take the reserved id's place in between
    for attempt in range(2):
        building_id = _building_id_for(url, organisation, source_sha256)
        for batch in batches:
            batch[0] = CopyColumn("building_id", np.full(batch[0].values.shape[0], building_id, dtype=INT8))
        parts = _leaf_partitions(building_id, batches)
        if graph is not None:
            parts += graph_partitions(building_id, graph)
        try:
            _save_staged(url, building_id, parts, upsert, storeys, stairs, graph, ctx)
        except _BuildingIdTaken:
            if attempt:
                raise
            continue
        return building_id
    raise AssertionError("unreachable")


def _frame_columns(origin_xyz: Sequence[float], rotation_deg: float, frame: OctreeFrame) -> dict[str, Any]:
    """The buildings row's frame columns: local origin and rotation, leaf size, depth and octree root."""
    return {
        "origin_x": float(origin_xyz[0]),
        "origin_y": float(origin_xyz[1]),
        "origin_z": float(origin_xyz[2]),
        "rotation_deg": float(rotation_deg),
        "leaf_size_m": float(frame.leaf_size_m),
        "depth": int(frame.depth),
        "root_x": float(frame.origin[0]),
        "root_y": float(frame.origin[1]),
        "root_z": float(frame.origin[2]),
    }


def _upsert_building(values: dict[str, Any]) -> Any:
    """INSERT of the buildings row ``values`` under a bound ``id`` that updates the row of the same
    organisation and source instead, returning the id."""
    # the id is reserved before the transaction (the leaves are staged under it); an existing row keeps its id
    insert_building = pg_insert(tables.buildings).values({**values, "id": bindparam("id")})
    return insert_building.on_conflict_do_update(
        constraint="buildings_organisation_source_key",
        # a re-processed building keeps the georeference set on it unless the caller brings a new one
        set_={
            **{
                key: insert_building.excluded[key]
                for key in values
                if not (key in ("srid", "georeference") and values[key] is None)
            },
            "updated_at": func.now(),
        },
    ).returning(tables.buildings.c.id)


def _save_staged(
    url: str,
    building_id: int,
    parts: list[Partition],
    upsert: Any,
    storeys: list[dict[str, Any]] | None,
    stairs: list[dict[str, Any]] | None,
    graph: NavGraph | None,
    ctx: BuildContext,
) -> None:
    """Stage the partitions on other connections while one transaction writes the rest, then swap them in."""
    now_s, token = int(time.time()), secrets.token_hex(4)
    partitions.drop_stale(url, now_s)
    with ThreadPoolExecutor(max_workers=STAGING_CONNECTIONS) as pool:
        stagings = [
            pool.submit(partitions.stage, url, part, now_s=now_s, token=token, pool=pool) for part in parts
        ]
        try:
            with transaction(url) as connection:
                with ctx.stage("db: rows"):
                    # the reserved id for a new building; an existing one keeps its own
                    saved_id = int(connection.execute(upsert, {"id": building_id}).scalar_one())
                    if saved_id != building_id:
                        raise _BuildingIdTaken(f"building {saved_id} was saved meanwhile")
                    for child in (tables.storeys, tables.stairs):
                        connection.execute(delete(child).where(child.c.building_id == building_id))
                    _insert_storeys_and_stairs(connection, building_id, storeys, stairs)
                    if graph is not None:
                        replace_layers(connection, building_id, graph)
                with ctx.stage("db: COPY"):
                    staged = [staging.result() for staging in stagings]
                with ctx.stage("db: index"):
                    for table in staged:
                        table.wait()
                with ctx.stage("db: swap"):
                    retired = _swap_in(connection, building_id, staged)
        except BaseException:
            # the staged tables are nobody's: their builds end, then they go (a swap renamed them)
            partitions.discard(url, stagings)
            raise
    with ctx.stage("db: drop old"):
        partitions.drop(url, retired)


def _insert_storeys_and_stairs(
    connection: Connection,
    building_id: int,
    storeys: list[dict[str, Any]] | None,
    stairs: list[dict[str, Any]] | None,
) -> None:
    if storeys:
        # every row names every column: a multi-row insert takes its columns from the first row
        defaults = {"ceiling_z": None, "landing": False, "area_m2": None}
        rows = [
            {
                **defaults,
                **_plain(storey, _STOREY_COLUMNS),
                "position": position,
                "building_id": building_id,
            }
            for position, storey in enumerate(storeys)
        ]
        connection.execute(insert(tables.storeys), rows)
    if stairs:
        statement = insert(tables.stairs).values(
            footprint=func.ST_GeomFromText(bindparam("footprint_wkt"), 0)
        )
        rows = [
            {
                **dict.fromkeys(_STAIR_COLUMNS),
                **_plain(stair, _STAIR_COLUMNS),
                "building_id": building_id,
                "footprint_wkt": _footprint_wkt(stair.get("footprint")),
            }
            for stair in stairs
        ]
        connection.execute(statement, rows)


def copy_unindexed(
    url: str,
    octree: Octree,
    *,
    leaf_class: np.ndarray | None = None,
    leaf_storey: np.ndarray | None = None,
    leaf_normals: np.ndarray | None = None,
    graph: NavGraph | None = None,
) -> int:
    """The floor of :func:`save_building`: a plain binary COPY of the same leaf and graph rows into
    unindexed temporary tables (no key, no index, no constraint), in one transaction; returns the rows.

    Benchmarks compare the whole save against it; nothing outlives the transaction (the temporary tables
    are dropped at its commit).
    """
    batches = leaf_batches(
        0, octree, leaf_class=leaf_class, leaf_storey=leaf_storey, leaf_normals=leaf_normals
    )
    node_batches, edge_batches = graph_batches(0, graph) if graph is not None else ([], [])
    with transaction(url) as connection:
        psycopg_connection = connection.connection.driver_connection
        assert psycopg_connection is not None
        with psycopg_connection.cursor() as cursor:
            rows = 0
            for table, table_batches in (
                ("leaves", batches), ("graph_nodes", node_batches), ("graph_edges", edge_batches)
            ):
                if not table_batches:
                    continue
                cursor.execute(
                    sql.SQL("CREATE TEMP TABLE {} (LIKE octonav.{}) ON COMMIT DROP").format(
                        sql.Identifier(f"plain_{table}"), sql.Identifier(table)
                    )
                )
                rows += copy_binary(cursor, f"plain_{table}", table_batches, schema="pg_temp")
    return rows


def building_info(url: str, building_id: int) -> dict[str, Any]:
    """The building row plus ``full_leaf_count``, ``empty_leaf_count``, ``storey_count``, ``stair_count``.

    Raises
    ------
    NotFound
        If no building has this id.
    """
    leaves, storeys, stairs = tables.leaves, tables.storeys, tables.stairs
    counts = {
        "full_leaf_count": select(func.count()).where(leaves.c.building_id == building_id, leaves.c.occupied),
        "empty_leaf_count": select(func.count()).where(
            leaves.c.building_id == building_id, ~leaves.c.occupied
        ),
        "storey_count": select(func.count()).where(storeys.c.building_id == building_id),
        "stair_count": select(func.count()).where(stairs.c.building_id == building_id),
    }
    query = select(
        tables.buildings, *(subquery.scalar_subquery().label(key) for key, subquery in counts.items())
    ).where(tables.buildings.c.id == building_id)
    with transaction(url) as connection:
        row = connection.execute(query).mappings().first()
    if row is None:
        raise NotFound(f"no building with id {building_id}")
    return dict(row)


def delete_building(url: str, building_id: int) -> None:
    """Delete a building with its storeys, stairs and leaf partition.

    Raises
    ------
    NotFound
        If no building has this id.
    """
    with transaction(url) as connection:
        deleted = connection.execute(delete(tables.buildings).where(tables.buildings.c.id == building_id))
        if deleted.rowcount == 0:
            raise NotFound(f"no building with id {building_id}")


def count_rows(url: str) -> dict[str, int]:
    """Row count of each table holding a building's data (for tests and health checks)."""
    building_tables = (tables.buildings, tables.leaves, tables.storeys, tables.stairs)
    with transaction(url) as connection:
        return {
            table.name: int(connection.execute(select(func.count()).select_from(table)).scalar_one())
            for table in building_tables
        }

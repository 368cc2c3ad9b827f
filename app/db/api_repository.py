"""Repository functions of the REST API: the buildings one organisation sees, lists, reads and deletes.

API keys live in :mod:`app.db.key_repository`, the leaves and graph as GeoJSON in
:mod:`app.db.feature_repository`.

Every query is scoped to an organisation: a building of another organisation is reported exactly like a
building that does not exist (:class:`~app.errors.NotFound`, one message for both), so ids leak nothing
across tenants. Callers name a building by its public id (:mod:`app.public_ids`) once,
:func:`resolve_building`; the row id it returns is for the queries that follow and never leaves the API.
Geometries are read in the building's local frame; callers map them to input coordinates with the
building's :class:`~app.frame.LocalFrame` (:func:`building_frame`).
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import and_, delete, func, select, union

from app.db import tables
from app.db.connection import transaction
from app.db.feature_repository import graph_edges, graph_nodes
from app.errors import Conflict, InvalidConfig, NotFound, Unauthorized
from app.frame import LocalFrame
from app.jobs.repository import remove_unreferenced
from app.public_ids import RowRef, is_building_id

ACTIVE_JOB_STATES = ("queued", "running")
#: the message of every unknown building: missing, malformed id and another organisation's are alike
NO_BUILDING = "no building with this id"


def _owned(building_id: int, organisation: str) -> Any:
    b = tables.buildings
    return and_(b.c.id == building_id, b.c.organisation == organisation)


def _latest_job(building_id_column: Any) -> Any:
    j = tables.jobs
    return (
        select(func.json_build_object("id", j.c.public_id, "state", j.c.state))
        .where(j.c.building_id == building_id_column)
        .order_by(j.c.id.desc())
        .limit(1)
        .scalar_subquery()
    )


def resolve_building(url: str, organisation: str, public_id: str) -> RowRef:
    """The building of ``public_id`` in the organisation.

    Raises
    ------
    NotFound
        ``public_id`` is malformed or names no building of the organisation.
    """
    if not is_building_id(public_id):  # a NUL or any other odd text never reaches the database
        raise NotFound(NO_BUILDING)
    b = tables.buildings
    query = select(b.c.id).where(b.c.public_id == public_id, b.c.organisation == organisation)
    with transaction(url) as connection:
        building_id = connection.execute(query).scalar_one_or_none()
    if building_id is None:
        raise NotFound(NO_BUILDING)
    return RowRef(int(building_id), public_id)


def list_buildings(
    url: str, organisation: str, *, limit: int, after: str | None = None
) -> list[dict[str, Any]]:
    """One page of the organisation's buildings in creation (row id) order, after the building of public id
    ``after``, each with its latest job (or None); ``id`` is the public id.

    Raises
    ------
    InvalidConfig
        ``after`` names no building of the organisation (deleted since the previous page was read).
    """
    b = tables.buildings
    query = select(
        b.c.public_id.label("id"),
        b.c.name,
        b.c.status,
        b.c.point_count,
        b.c.source_sha256,
        b.c.created_at,
        b.c.updated_at,
        _latest_job(b.c.id).label("latest_job"),
    ).where(b.c.organisation == organisation)
    with transaction(url) as connection:
        if after is not None:
            after_id = connection.execute(
                select(b.c.id).where(b.c.public_id == after, b.c.organisation == organisation)
            ).scalar_one_or_none()
            if after_id is None:
                raise InvalidConfig("the cursor's building was deleted; list the buildings from the start")
            query = query.where(b.c.id > after_id)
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
        f"graph_{name}_count": select(func.count()).select_from(rows).where(rows.c.building_id == b.c.id)
        for name, rows in (("node", graph_nodes), ("edge", graph_edges))
    }
    query = select(
        b,
        *(count.scalar_subquery().label(name) for name, count in counts.items()),
        _latest_job(b.c.id).label("latest_job"),
    ).where(_owned(building_id, organisation))
    with transaction(url) as connection:
        row = connection.execute(query).mappings().first()
    if row is None:
        raise NotFound(NO_BUILDING)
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
        raise NotFound(NO_BUILDING)
    return LocalFrame.from_degrees(row[:3], row[3])


def route_building(url: str, key_hash: str, public_id: str) -> tuple[RowRef, LocalFrame, datetime]:
    """The building of ``public_id``, its frame and ``updated_at``, if the unrevoked key of SHA-256
    ``key_hash`` may see it, in one query.

    A route request needs the caller's organisation, the building's ownership, its frame and the version of
    its stored graph (``updated_at``): one statement joins them, so a request costs one round trip.

    Raises
    ------
    Unauthorized
        The key is unknown or revoked.
    NotFound
        A malformed id, or no building with this id in the key's organisation.
    """
    keys, b = tables.api_keys, tables.buildings
    # a malformed id matches no building, and the key is still checked (401 before 404)
    wanted = public_id if is_building_id(public_id) else None
    joined = keys.outerjoin(b, and_(b.c.public_id == wanted, b.c.organisation == keys.c.organisation))
    query = (
        select(b.c.id, b.c.origin_x, b.c.origin_y, b.c.origin_z, b.c.rotation_deg, b.c.updated_at)
        .select_from(joined)
        .where(keys.c.key_sha256 == key_hash, keys.c.revoked_at.is_(None))
    )
    with transaction(url) as connection:
        row = connection.execute(query).first()
    if row is None:
        raise Unauthorized("invalid or revoked API key")
    if row[0] is None:
        raise NotFound(NO_BUILDING)
    frame = LocalFrame.from_degrees(row[1:4], row[4])
    return RowRef(int(row[0]), public_id), frame, row[5]


def delete_building(url: str, organisation: str, building: RowRef) -> None:
    """Delete one of the organisation's buildings with all its rows (leaves, storeys, stairs, graph), and
    its stored upload once nothing else refers to it.

    Raises
    ------
    NotFound
        No building with this id in the organisation.
    Conflict
        A job of this building is still queued or running.
    """
    j, building_id = tables.jobs, building.id
    active = select(j.c.public_id).where(j.c.building_id == building_id, j.c.state.in_(ACTIVE_JOB_STATES))
    with transaction(url) as connection:
        owned = connection.execute(
            select(tables.buildings.c.id).where(_owned(building_id, organisation)).with_for_update()
        ).first()
        if owned is None:
            raise NotFound(NO_BUILDING)
        job = connection.execute(active.limit(1)).scalar_one_or_none()
        if job is not None:
            raise Conflict(
                f"building {building.public_id} is being processed by job {job}; delete it when it is done"
            )
        sources = connection.execute(
            union(
                select(tables.buildings.c.source_path).where(tables.buildings.c.id == building_id),
                select(j.c.source_path).where(j.c.building_id == building_id),
                select(j.c.trajectory_path).where(j.c.building_id == building_id),
            )
        ).scalars()
        paths = [Path(path) for path in sources if path is not None]
        connection.execute(delete(tables.buildings).where(tables.buildings.c.id == building_id))
        # the shared upload goes when no other building or job of any organisation refers to it
        remove_unreferenced(connection, paths)

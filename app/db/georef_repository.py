"""Repository functions of georeferencing and exits: the building's georeference record and the occupied
leaves the exit search needs (the only SQL of the georeference, exits and IndoorGML endpoints)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import text

from app.db.connection import transaction
from app.errors import NotFound


def set_georeference(url: str, organisation: str, building_id: int, record: dict[str, Any]) -> None:
    """Store ``record`` (from :func:`app.georef.georeference`) and its EPSG code on the building.

    Raises
    ------
    NotFound
        No building with this id in the organisation.
    """
    with transaction(url) as connection:
        updated = connection.execute(
            text(
                "UPDATE octonav.buildings SET georeference = CAST(:record AS jsonb), srid = :epsg, "
                "updated_at = now() WHERE id = :id AND organisation = :org"
            ),
            {
                "record": json.dumps(record),
                "epsg": int(record["epsg"]),
                "id": building_id,
                "org": organisation,
            },
        ).rowcount
    if updated == 0:
        raise NotFound(f"no building with id {building_id}")


def get_georeference(url: str, organisation: str, building_id: int) -> dict[str, Any] | None:
    """The building's georeference record, None when it has none.

    Raises
    ------
    NotFound
        No building with this id in the organisation.
    """
    with transaction(url) as connection:
        row = connection.execute(
            text("SELECT georeference FROM octonav.buildings WHERE id = :id AND organisation = :org"),
            {"id": building_id, "org": organisation},
        ).first()
    if row is None:
        raise NotFound(f"no building with id {building_id}")
    return row[0]


def occupied_leaf_centres(
    url: str, building_id: int, boxes: Sequence[tuple[Sequence[float], Sequence[float]]]
) -> np.ndarray:
    """Centres of the occupied leaves touching any of ``boxes`` ((lo_xyz, hi_xyz), local frame) as (m, 3)."""
    parts = []
    with transaction(url) as connection:
        # the driver's cursor: plain tuples convert to numpy ~40x faster than SQLAlchemy rows
        driver = connection.connection.driver_connection
        assert driver is not None
        with driver.cursor() as cursor:
            for lo, hi in boxes:
                cursor.execute(
                    "SELECT (ST_XMin(geom) + ST_XMax(geom)) / 2, (ST_YMin(geom) + ST_YMax(geom)) / 2, "
                    "(ST_ZMin(geom) + ST_ZMax(geom)) / 2 FROM octonav.leaves "
                    "WHERE building_id = %s AND occupied AND geom &&& ST_3DMakeBox("
                    "ST_MakePoint(%s, %s, %s), ST_MakePoint(%s, %s, %s))",
                    (building_id, *map(float, lo), *map(float, hi)),
                )
                parts.append(np.array(cursor.fetchall(), dtype=np.float64).reshape(-1, 3))
    return np.concatenate(parts) if parts else np.empty((0, 3))

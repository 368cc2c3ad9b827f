"""Buildings of the caller's organisation: list, read, delete, leaves, graph, labelled point cloud."""

from __future__ import annotations

import base64
import binascii
import json
import shutil
from collections.abc import Iterator
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Query, Response
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse

from app import storage
from app.api.deps import DbUrl, Organisation, OwnedBuilding
from app.api.errors import error_responses
from app.api.geojson import leaf_features
from app.api.georeference import CrsQuery, in_crs
from app.api.schemas import Building, BuildingPage, GraphCollection, LeafCollection
from app.api.validation import MAX_COORDINATE_M
from app.constants import CLASS_NAMES
from app.db import api_repository, feature_repository
from app.errors import InvalidConfig, NotFound
from app.public_ids import RowRef, is_building_id

router = APIRouter(prefix="/v1/buildings", tags=["buildings"], responses=error_responses(401, 404, 422))

_CLASS_CODES = {name: code for code, name in CLASS_NAMES.items()}
LABELLED_FILE = "labelled.laz"


def encode_cursor(*values: int) -> str:
    """Opaque keyset cursor of integers (``(level, code)`` of a leaf)."""
    return base64.urlsafe_b64encode(".".join(map(str, values)).encode()).decode().rstrip("=")


def decode_cursor(cursor: str, count: int) -> tuple[int, ...]:
    """The ``count`` integers of a cursor from :func:`encode_cursor`.

    Raises
    ------
    InvalidConfig
        The cursor was not made by this API.
    """
    try:
        text = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode()
        values = tuple(int(part) for part in text.split("."))
    except (binascii.Error, UnicodeDecodeError, ValueError):
        values = ()
    if len(values) != count or not all(-(2**63) <= v < 2**63 for v in values):
        raise InvalidConfig(f"cursor {cursor!r} is not valid; pass the next_cursor of the previous page")
    return values


def parse_numbers(
    text: str, counts: tuple[int, ...], what: str, *, max_abs: float = MAX_COORDINATE_M
) -> np.ndarray:
    """Comma-separated finite numbers within ``max_abs`` of zero, as many as one of ``counts``.

    Raises
    ------
    InvalidConfig
        Anything else.
    """
    try:
        values = np.array([float(part) for part in text.split(",")], np.float64)
    except ValueError:
        values = np.array([np.nan])
    if len(values) not in counts or not (np.all(np.isfinite(values)) and np.all(np.abs(values) <= max_abs)):
        raise InvalidConfig(
            f"{what} must be {' or '.join(map(str, counts))} comma-separated numbers, got {text!r}"
        )
    return values


def _leaf_class(value: str | None) -> int | None:
    if value is None:
        return None
    if value in _CLASS_CODES:
        return _CLASS_CODES[value]
    if value.isascii() and value.isdigit() and int(value) in CLASS_NAMES:  # "²".isdigit() is True
        return int(value)
    raise InvalidConfig(f"class must be one of {sorted(_CLASS_CODES)} or their codes {sorted(CLASS_NAMES)}")


@router.get("", response_model=BuildingPage, summary="List the organisation's buildings")
def list_buildings(
    url: DbUrl,
    organisation: Organisation,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    cursor: Annotated[str | None, Query(max_length=100)] = None,
) -> BuildingPage:
    # the cursor is the public id of the page's last building (a row id would count the buildings)
    if cursor is not None and not is_building_id(cursor):
        raise InvalidConfig(f"cursor {cursor!r} is not valid; pass the next_cursor of the previous page")
    rows = api_repository.list_buildings(url, organisation, limit=limit + 1, after=cursor)
    more = len(rows) > limit
    rows = rows[:limit]
    return BuildingPage.model_validate({"buildings": rows, "next_cursor": rows[-1]["id"] if more else None})


@router.get("/{building_id}", response_model=Building, summary="Status, storeys, stairs, counts and timings")
def get_building(building: OwnedBuilding, url: DbUrl, organisation: Organisation) -> Building:
    row = api_repository.get_building(url, organisation, building.id)
    summary: dict[str, Any] = row["summary"] or {}
    octree = summary.get("octree", {})
    return Building.model_validate(
        {
            **row,
            "id": building.public_id,
            "counts": {
                "points": row["point_count"],
                "full_leaves": octree.get("full_leaves"),
                "empty_leaves": octree.get("empty_leaves"),
                "storeys": len(summary.get("storeys", [])),
                "stairs": len(summary.get("stairs", [])),
                "graph_nodes": row["graph_node_count"],
                "graph_edges": row["graph_edge_count"],
            },
            "frame": {
                "origin": [row["origin_x"], row["origin_y"], row["origin_z"]],
                "rotation_deg": row["rotation_deg"],
                "leaf_size_m": row["leaf_size_m"],
                "depth": row["depth"],
                "srid": row["srid"],
            },
            "storeys": summary.get("storeys", []),
            "stairs": summary.get("stairs", []),
            "timings_s": summary.get("timings_s", {}),
        }
    )


@router.delete(
    "/{building_id}",
    status_code=204,
    response_class=Response,
    responses=error_responses(409),
    summary="Delete a building, its rows and its output files",
)
def delete_building(building: OwnedBuilding, url: DbUrl, organisation: Organisation) -> Response:
    api_repository.delete_building(url, organisation, building)
    shutil.rmtree(storage.building_dir(building.id), ignore_errors=True)
    return Response(status_code=204)


@router.get(
    "/{building_id}/leaves",
    response_model=LeafCollection,
    summary="Labelled leaves as GeoJSON, paginated",
)
def leaves(
    building: OwnedBuilding,
    url: DbUrl,
    organisation: Organisation,
    leaf_class: Annotated[
        str | None, Query(alias="class", max_length=20, description="class name (floor, wall, ...) or code")
    ] = None,
    storey: Annotated[int | None, Query(ge=-1, le=32767, description="storey number; -1: none")] = None,
    bbox: Annotated[
        str | None, Query(max_length=200, description="x0,y0,x1,y1 or x0,y0,z0,x1,y1,z1 (input coordinates)")
    ] = None,
    occupied: Annotated[bool, Query(description="full leaves (true) or empty space (false)")] = True,
    limit: Annotated[int, Query(ge=1, le=10000)] = 1000,
    cursor: Annotated[str | None, Query(max_length=100)] = None,
    crs: CrsQuery = None,
) -> JSONResponse:
    frame = api_repository.building_frame(url, organisation, building.id)
    footprint, z_range = None, None
    if bbox is not None:
        box = parse_numbers(bbox, (4, 6), "bbox")
        (x0, y0, x1, y1), z = (box, None) if len(box) == 4 else (box[[0, 1, 3, 4]], box[[2, 5]])
        corners = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        corners[:, 2] = frame.origin[2]
        footprint = frame.to_local(corners)[:, :2]
        if z is not None:
            z_range = (float(z.min() - frame.origin[2]), float(z.max() - frame.origin[2]))
    after = decode_cursor(cursor, 2) if cursor else None
    page = feature_repository.leaves_page(
        url,
        building.id,
        occupied=occupied,
        leaf_class=_leaf_class(leaf_class),
        storey=None if storey is None else storey,
        footprint_xy=footprint,
        z_range=z_range,
        after=(after[0], after[1]) if after else None,
        limit=limit + 1,
    )
    more = len(page["code"]) > limit
    page = {name: column[:limit] for name, column in page.items()}
    next_cursor = encode_cursor(int(page["level"][-1]), int(page["code"][-1])) if more else None
    collection = {"type": "FeatureCollection", "features": leaf_features(page, frame)}
    collection = in_crs(collection, url, organisation, building, crs)
    return JSONResponse({**collection, "next_cursor": next_cursor})


@router.get("/{building_id}/graph", response_model=GraphCollection, summary="Navigation graph as GeoJSON")
def graph(
    building: OwnedBuilding,
    url: DbUrl,
    organisation: Organisation,
    storey: Annotated[
        int | None, Query(ge=-1, le=32767, description="only nodes/edges of this storey")
    ] = None,
    crs: CrsQuery = None,
) -> Response:
    frame = api_repository.building_frame(url, organisation, building.id)
    if crs is not None:
        in_crs({"type": "FeatureCollection", "features": []}, url, organisation, building, crs)  # 422 first
    batches = feature_repository.graph_feature_batches(url, building.id, frame, storey=storey)
    return StreamingResponse(
        _graph_document(batches, url, organisation, building, crs), media_type="application/json"
    )


def _graph_document(
    batches: Iterator[list[str]], url: str, organisation: str, building: RowRef, crs: str | None
) -> Iterator[bytes]:
    """The FeatureCollection text, one batch of features at a time (each mapped to ``crs`` on its own)."""
    yield b'{"type": "FeatureCollection", "features": ['
    first = True
    for batch in batches:
        if crs is not None:
            collection = {"type": "FeatureCollection", "features": [json.loads(f) for f in batch]}
            batch = [json.dumps(f) for f in in_crs(collection, url, organisation, building, crs)["features"]]
        text = ", ".join(batch)
        if text:
            yield (("" if first else ", ") + text).encode()
            first = False
    yield b"]}"


@router.get(
    "/{building_id}/labelled.laz",
    response_class=FileResponse,
    responses={
        200: {"content": {"application/vnd.laszip": {}}, "description": "every input point, labelled"}
    },
    summary="The labelled point cloud (LAZ, input order, class codes and storey dimension)",
)
def labelled(building: OwnedBuilding) -> FileResponse:
    path = storage.building_dir(building.id) / LABELLED_FILE
    if not path.is_file():
        raise NotFound(
            f"building {building.public_id} has no {LABELLED_FILE} (it was not processed by the service)"
        )
    return FileResponse(
        path, media_type="application/vnd.laszip", filename=f"building-{building.public_id}.laz"
    )

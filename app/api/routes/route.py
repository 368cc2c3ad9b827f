"""Routes across storeys for an actor profile, with closed areas and several targets.

A route request is CPU-bound (the route itself); its database work is one query, checking the key and the
building's ownership and reading its frame and graph version together, and that answer is reused for
``ACCESS_TTL_S`` seconds per key and building.
"""

from __future__ import annotations

import time
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse

from app.api.deps import ApiKey, DbUrl, ResourceId
from app.api.errors import error_responses
from app.api.georeference import in_crs
from app.api.routes.buildings import parse_numbers
from app.api.schemas import BoxClosureIn, RouteFeature, RouteRequest
from app.db import api_repository, key_repository
from app.errors import NoRoute
from app.pipeline import LocalFrame
from app.profiles import ActorProfile, profile_from_dict
from app.routing import route_query, router_for_version

router = APIRouter(prefix="/v1/buildings", tags=["routing"], responses=error_responses(401, 404, 422))

_ROUTE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"description": "the route as a GeoJSON Feature (LineString Z, input coordinates)"},
    **error_responses(401, 404, 422),
}
_ROUTE_RESPONSES[404]["description"] = "no such building, or no route for the profile (code no_route)"


#: seconds a key's access to a building (and its frame and graph version) is reused without asking the
#: database: revoking the key, deleting or re-processing the building take effect within this time
ACCESS_TTL_S = 10.0
#: cached (key, building) pairs; beyond this the cache starts afresh (a bound, not an LRU)
ACCESS_CACHE_SIZE = 4096

OutputCrs = Annotated[
    str | None,
    Query(
        max_length=30,
        description="CRS of the returned route, e.g. EPSG:4326 (needs a georeference); the query points "
        "are always in the building's input coordinates",
    ),
]

_access: dict[tuple[str, str, int], tuple[float, LocalFrame, datetime]] = {}


def _building_access(url: str, key: str, building_id: int) -> tuple[LocalFrame, datetime]:
    """:func:`api_repository.route_building`, remembered for ``ACCESS_TTL_S`` per key and building (only
    successes: an unknown key or building is asked again every time)."""
    cache_key, now = (url, key_repository.key_sha256(key), building_id), time.monotonic()
    hit = _access.get(cache_key)
    if hit is not None and now - hit[0] < ACCESS_TTL_S:
        return hit[1], hit[2]
    frame, updated_at = api_repository.route_building(url, key, building_id)
    if len(_access) >= ACCESS_CACHE_SIZE:
        _access.clear()
    _access[cache_key] = (now, frame, updated_at)
    return frame, updated_at


def _route(
    url: str,
    key: str,
    building_id: int,
    start: list[float],
    targets: list[list[float]] | list[float],
    profile: str | ActorProfile,
    boxes: list[list[float]],
    polygons: list[dict[str, Any]],
    crs: str | None = None,
) -> JSONResponse:
    # key, ownership, frame and graph version in one (cached) query; the router is cached per graph version
    frame, updated_at = _building_access(url, key, building_id)
    router_ = router_for_version(url, building_id, updated_at)
    feature = route_query(router_, frame, start, targets, profile, avoid_boxes=boxes, avoid_polygons=polygons)
    if not feature["properties"]["reachable"]:
        raise NoRoute(feature["properties"]["reason"])
    if crs is not None:
        organisation = key_repository.organisation_for_key(url, key) or ""
        feature = in_crs(feature, url, organisation, building_id, crs)
    return JSONResponse(feature)


@router.get(
    "/{building_id}/route",
    response_model=RouteFeature,
    responses=_ROUTE_RESPONSES,
    summary="Shortest route between two points for a built-in profile",
)
def get_route(
    building_id: ResourceId,
    url: DbUrl,
    key: ApiKey,
    start: Annotated[str, Query(alias="from", max_length=100, description="x,y,z (input coordinates)")],
    to: Annotated[
        list[str], Query(max_length=100, description="x,y,z; repeat for several targets (the nearest wins)")
    ],
    profile: Annotated[str, Query(pattern="^(person|firefighter|wheelchair)$")] = "person",
    avoid: Annotated[
        list[str], Query(max_length=100, description="closed box x0,y0,z0,x1,y1,z1; repeatable")
    ] = [],  # noqa: B006 - FastAPI copies defaults per request
    crs: OutputCrs = None,
) -> JSONResponse:
    targets = [parse_numbers(t, (3,), "to").tolist() for t in to]
    boxes = [parse_numbers(box, (6,), "avoid").tolist() for box in avoid]
    start_xyz = parse_numbers(start, (3,), "from").tolist()
    return _route(url, key, building_id, start_xyz, targets, profile, boxes, [], crs)


@router.post(
    "/{building_id}/route",
    response_model=RouteFeature,
    responses=_ROUTE_RESPONSES,
    summary="Route with a custom profile, closed boxes or polygons and several targets",
)
def post_route(
    building_id: ResourceId, query: RouteRequest, url: DbUrl, key: ApiKey, crs: OutputCrs = None
) -> JSONResponse:
    profile: str | ActorProfile
    if isinstance(query.profile, str):
        profile = query.profile
    else:
        profile = profile_from_dict(query.profile.model_dump(exclude_none=True))
    boxes = [c.box for c in query.closures if isinstance(c, BoxClosureIn)]
    polygons = [
        {"xy": c.polygon, "z_min": c.z_min, "z_max": c.z_max}
        for c in query.closures
        if not isinstance(c, BoxClosureIn)
    ]
    return _route(url, key, building_id, query.start, query.to, profile, boxes, polygons, crs)

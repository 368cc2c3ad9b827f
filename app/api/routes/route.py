"""Routes across storeys for an actor profile, with closed areas and several targets.

A route request is CPU-bound (the route itself); its database work is one query, checking the key and the
building's ownership and reading its frame and graph version together, and that answer is reused for
``ACCESS_TTL_S`` seconds per key and building.

The endpoints are ``async``: a request that is a table look-up on warm caches (the key's access and the
building's router in memory, a built-in profile, no closures, no output CRS) is answered on the event loop
in a millisecond or two, so concurrent requests are served one after another in arrival order instead of
sharing the interpreter in the thread pool (where every request in flight takes as long as all of them
together). Anything that waits for the database, loads a graph or searches (closures, custom profiles) runs
in the thread pool. ``key`` below is always the SHA-256 of the caller's API key
(:data:`~app.api.deps.KeySha256`).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from datetime import datetime
from typing import Annotated, Any

from cachetools import TTLCache
from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from app.api.deps import BuildingPublicId, DbUrl, KeySha256, Settings
from app.api.errors import error_responses
from app.api.georeference import in_crs
from app.api.routes.buildings import parse_numbers
from app.api.schemas import BoxClosureIn, RouteFeature, RouteRequest
from app.db import api_repository, key_repository
from app.errors import NoRoute
from app.frame import LocalFrame
from app.profiles import BUILTIN_PROFILES, ActorProfile, profile_from_dict
from app.public_ids import RowRef
from app.routing import Router, cached_router, route_query, router_for_version

router = APIRouter(prefix="/v1/buildings", tags=["routing"], responses=error_responses(401, 404, 422))

_ROUTE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"description": "the route as a GeoJSON Feature (LineString Z, input coordinates)"},
    **error_responses(401, 404, 422),
}
_ROUTE_RESPONSES[404]["description"] = "no such building, or no route for the profile (code no_route)"


#: seconds a key's access to a building (and its frame and graph version) is reused without asking the
#: database: revoking the key, deleting or re-processing the building take effect within this time
ACCESS_TTL_S = 0.5
#: cached (key, building) pairs; the least recently used go first beyond this
ACCESS_CACHE_SIZE = 4096

OutputCrs = Annotated[
    str | None,
    Query(
        max_length=30,
        description="CRS of the returned route, e.g. EPSG:4326 (needs a georeference); the query points "
        "are always in the building's input coordinates",
    ),
]

_Access = tuple[RowRef, LocalFrame, datetime]
#: by (url, key, public id of the building): the answer, forgotten ``ACCESS_TTL_S`` after it was asked
_access: TTLCache[tuple[str, str, str], _Access] = TTLCache(
    maxsize=ACCESS_CACHE_SIZE, ttl=ACCESS_TTL_S, timer=time.monotonic
)
_access_lock = threading.Lock()  # cachetools' caches are not thread-safe; requests run in a thread pool


def _cached_access(url: str, key: str, building_id: str) -> _Access | None:
    """The remembered answer of :func:`api_repository.route_building`, or None when it is older than
    ``ACCESS_TTL_S`` or was never asked (no I/O)."""
    with _access_lock:
        return _access.get((url, key, building_id))


def _building_access(url: str, key: str, building_id: str) -> _Access:
    """:func:`api_repository.route_building`, remembered for ``ACCESS_TTL_S`` per key and building (only
    successes: an unknown key or building is asked again every time)."""
    hit = _cached_access(url, key, building_id)
    if hit is not None:
        return hit
    access = api_repository.route_building(url, key, building_id)
    with _access_lock:
        _access[(url, key, building_id)] = access
    return access


@dataclass(frozen=True)
class _Query:
    """One route request, parsed: input coordinates, a built-in profile name or a custom profile."""

    start: list[float]
    targets: list[list[float]] | list[float]  # one x, y, z or several
    profile: str | ActorProfile
    boxes: list[list[float]]
    polygons: list[dict[str, Any]]
    crs: str | None
    time_budget_s: float | None = None

    @property
    def is_lookup(self) -> bool:
        """Answered from portal tables once warm: a built-in profile, no closures, input coordinates."""
        plain = not self.boxes and not self.polygons and self.crs is None
        return plain and isinstance(self.profile, str) and self.profile in BUILTIN_PROFILES


_Warm = tuple[RowRef, LocalFrame, Router]


def _warm(url: str, key: str, building_id: str, query: _Query) -> _Warm | None:
    """The building, frame and router when ``query`` needs neither the database nor a search: a look-up
    whose key access and router are cached, with the profile's tables built; else None (no I/O)."""
    access = _cached_access(url, key, building_id) if query.is_lookup else None
    if access is None:
        return None
    building, frame, updated_at = access
    router_ = cached_router(url, building.id, updated_at)
    if router_ is None or not router_.has_tables(BUILTIN_PROFILES[str(query.profile)]):
        return None
    return building, frame, router_


def _answer(url: str, key: str, building_id: str, query: _Query, warm: _Warm | None = None) -> JSONResponse:
    if warm is None:
        # key, ownership, frame and graph version in one (cached) query; the router is cached per version
        building, frame, updated_at = _building_access(url, key, building_id)
        warm = building, frame, router_for_version(url, building.id, updated_at)
    building, frame, router_ = warm
    q = query
    feature = route_query(
        router_, frame, q.start, q.targets, q.profile, q.boxes, q.polygons, time_budget_s=q.time_budget_s
    )
    if not feature["properties"]["reachable"]:
        raise NoRoute(feature["properties"]["reason"])
    if q.crs is not None:
        organisation = key_repository.organisation_for_key_sha256(url, key) or ""
        feature = in_crs(feature, url, organisation, building, q.crs)
    return JSONResponse(feature)


async def _route(url: str, key: str, building_id: str, query: _Query) -> JSONResponse:
    """Answer on the event loop when warm (see the module docstring), else in the thread pool."""
    warm = _warm(url, key, building_id, query)
    if warm is not None:
        return _answer(url, key, building_id, query, warm)
    return await run_in_threadpool(_answer, url, key, building_id, query)


@router.get(
    "/{building_id}/route",
    response_model=RouteFeature,
    responses=_ROUTE_RESPONSES,
    summary="Shortest route between two points for a built-in profile",
)
async def get_route(
    building_id: BuildingPublicId,
    url: DbUrl,
    key: KeySha256,
    settings: Settings,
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
    query = _Query(
        start=parse_numbers(start, (3,), "from").tolist(),
        targets=[parse_numbers(t, (3,), "to").tolist() for t in to],
        profile=profile,
        # any finite box: it is clipped to the building
        boxes=[parse_numbers(box, (6,), "avoid", max_abs=math.inf).tolist() for box in avoid],
        polygons=[],
        crs=crs,
        time_budget_s=settings.route_time_budget_s,
    )
    return await _route(url, key, building_id, query)


@router.post(
    "/{building_id}/route",
    response_model=RouteFeature,
    responses=_ROUTE_RESPONSES,
    summary="Route with a custom profile, closed boxes or polygons and several targets",
)
async def post_route(
    building_id: BuildingPublicId,
    query: RouteRequest,
    url: DbUrl,
    key: KeySha256,
    settings: Settings,
    crs: OutputCrs = None,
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
    parsed = _Query(query.start, query.to, profile, boxes, polygons, crs, settings.route_time_budget_s)
    return await _route(url, key, building_id, parsed)

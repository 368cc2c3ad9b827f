"""Request dependencies: the database URL, the API settings and the caller's organisation.

A key is accepted from the ``X-API-Key`` header, an ``Authorization: Bearer <key>`` header or the
``api_key`` query parameter (kept for old links; the access log never shows it). Pages a browser opens
carry a short-lived signed view token (``?token=``, :mod:`app.api.tokens`) instead: it stands for the key
that asked for it, on one building. Only the SHA-256 of a key is looked up.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Request, Security
from fastapi.security import APIKeyHeader, APIKeyQuery, HTTPAuthorizationCredentials, HTTPBearer

from app.api import tokens
from app.api.settings import ApiSettings
from app.db import api_repository, key_repository
from app.errors import Unauthorized
from app.public_ids import BUILDING_ID_PATTERN, JOB_ID_PATTERN, RowRef

_header_key = APIKeyHeader(name="X-API-Key", auto_error=False, scheme_name="ApiKeyHeader")
_bearer_key = HTTPBearer(auto_error=False, scheme_name="BearerKey", description="an octonav API key")
_query_key = APIKeyQuery(name="api_key", auto_error=False, scheme_name="ApiKeyQuery")
_query_token = APIKeyQuery(
    name="token",
    auto_error=False,
    scheme_name="ViewToken",
    description="a short-lived view token of one building (POST /v1/buildings/{building_id}/view-token)",
)


# Dependencies that do no I/O are ``async def``: FastAPI runs a sync dependency in its thread pool, and the
# hop costs more than the work (a route request made three of them).
async def db_url(request: Request) -> str:
    """The libpq URL the app serves (resolved once at start-up)."""
    return str(request.app.state.database_url)


async def settings(request: Request) -> ApiSettings:
    """The app's :class:`ApiSettings`."""
    return request.app.state.settings  # type: ignore[no-any-return]


#: a building's public id in a path; anything else is 404 like an id of another organisation (the
#: pattern documents the form and is checked by hand, so a malformed id is never a 422 that tells them apart)
BuildingPublicId = Annotated[
    str, Path(description="public id of a building", json_schema_extra={"pattern": BUILDING_ID_PATTERN})
]
#: a job's public id in a path, likewise
JobPublicId = Annotated[
    str, Path(description="public id of a job", json_schema_extra={"pattern": JOB_ID_PATTERN})
]
DbUrl = Annotated[str, Depends(db_url)]
Settings = Annotated[ApiSettings, Depends(settings)]


async def api_key_sha256(
    request: Request,
    header_key: Annotated[str | None, Security(_header_key)],
    bearer: Annotated[HTTPAuthorizationCredentials | None, Security(_bearer_key)],
    query_key: Annotated[str | None, Security(_query_key)],
    query_token: Annotated[str | None, Security(_query_token)],
) -> str:
    """The SHA-256 of the request's API key as sent, or of the key a view token stands for (not yet
    checked against the stored keys).

    Raises
    ------
    Unauthorized
        No key and no token, or a token that is invalid, expired or for another building.
    """
    key = header_key or (bearer.credentials if bearer else None) or query_key
    if key:
        return key_repository.key_sha256(key)
    if query_token:
        grant = tokens.verify(request.app.state.token_secret, query_token)
        if str(grant.building_id) != request.path_params.get("building_id"):
            raise Unauthorized("the view token is for another building")
        return grant.key_sha256
    raise Unauthorized("missing API key: send it as the X-API-Key header or Authorization: Bearer <key>")


KeySha256 = Annotated[str, Depends(api_key_sha256)]
"""The key's hash unchecked, for endpoints that check it in the same query as the resource (the route)."""


def organisation(url: DbUrl, key_hash: KeySha256) -> str:
    """The organisation of the request's API key.

    Raises
    ------
    Unauthorized
        No key, or a key that is unknown or revoked.
    """
    found = key_repository.organisation_for_key_sha256(url, key_hash)
    if found is None:
        raise Unauthorized("invalid or revoked API key")
    return found


Organisation = Annotated[str, Depends(organisation)]


def owned_building(building_id: BuildingPublicId, url: DbUrl, organisation: Organisation) -> RowRef:
    """The building of the path's public id, if the caller's organisation owns it.

    Raises
    ------
    NotFound
        A malformed id, no such building, or a building of another organisation (one answer for all).
    """
    return api_repository.resolve_building(url, organisation, building_id)


OwnedBuilding = Annotated[RowRef, Depends(owned_building)]

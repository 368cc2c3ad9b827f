"""The FastAPI application: ``create_app`` wires settings, the error handler and the routers."""

from __future__ import annotations

import importlib
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool

import app as octonav
from app.api import errors, tokens
from app.api.access_log import redact_credentials_in_access_log
from app.api.limits import BodyLimit
from app.api.routes import buildings, health, jobs, route, uploads
from app.api.settings import ApiSettings
from app.db.settings import database_url as resolve_database_url

#: routers other parts of octonav contribute, included when their module is installed
OPTIONAL_ROUTERS = ("app.api.georeference", "app.api.view")

DESCRIPTION = """\
Indoor point clouds in, enriched octrees and multi-storey routes out.

Every `/v1` endpoint needs an API key (`X-API-Key: <key>` or `Authorization: Bearer <key>`; `octonav keys
create --org NAME` makes one) and sees only its organisation's buildings and jobs. Coordinates are the
building's input coordinates. Errors have the body `{"error": {"code": ..., "message": ...}}`.
"""


def create_app(
    database_url: str | None = None,
    *,
    max_upload_bytes: int | None = None,
    max_points: int | None = None,
) -> FastAPI:
    """The octonav REST API.

    Parameters
    ----------
    database_url
        libpq URL; default ``$DATABASE_URL`` or the embedded cluster, resolved at start-up.
    max_upload_bytes
        Largest upload request body (default ``$OCTONAV_MAX_UPLOAD_BYTES`` or 2 GiB); more is 413.
    max_points
        Largest point count of an uploaded cloud (default ``$OCTONAV_MAX_POINTS`` or the ingest limit).
    """
    settings = ApiSettings.from_environment(max_upload_bytes=max_upload_bytes, max_points=max_points)

    @asynccontextmanager
    async def lifespan(api: FastAPI) -> AsyncIterator[None]:
        # resolving may start the embedded cluster: off the event loop
        api.state.database_url = await run_in_threadpool(resolve_database_url, database_url)
        api.state.token_secret = await run_in_threadpool(tokens.load_secret, settings.token_secret)
        yield

    api = FastAPI(
        title="octonav",
        version=octonav.__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
    )
    api.add_middleware(
        BodyLimit,
        default_bytes=settings.max_json_bytes,
        upload_path=uploads.UPLOAD_PATH,
        upload_bytes=settings.max_upload_bytes,
        idle_s=settings.body_idle_timeout_s,
        min_rate=settings.body_min_rate_bytes_s,
        grace_s=settings.body_grace_s,
    )
    api.state.settings = settings
    redact_credentials_in_access_log()
    errors.install(api)
    api.include_router(health.router)
    api.include_router(uploads.router)
    for module in (buildings, route, jobs):
        api.include_router(module.router)
    for name in OPTIONAL_ROUTERS:
        try:
            contributed = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise  # the module exists but one of its imports is missing: a real error
            continue
        api.include_router(contributed.router)
    _document_body_errors(api)
    return api


def _document_body_errors(api: FastAPI) -> None:
    """Every operation that reads a body can answer 400 (unparsable body) and 413 (over the body cap)."""
    build_schema = api.openapi

    def openapi() -> dict[str, Any]:
        if api.openapi_schema is None:
            schema = build_schema()
            error_ref = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorResponse"}}}
            for operation in (op for path in schema["paths"].values() for op in path.values()):
                if "requestBody" in operation:
                    for status, phrase in (("400", "Bad Request"), ("413", "Content Too Large")):
                        operation["responses"].setdefault(
                            status, {"description": phrase, "content": error_ref}
                        )
            api.openapi_schema = schema
        return api.openapi_schema

    api.openapi = openapi  # type: ignore[method-assign]

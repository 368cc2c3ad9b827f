"""One mapping from octonav errors (and FastAPI's own) to HTTP responses.

Every error body has the same shape, ``{"error": {"code": ..., "message": ...}}``: ``code`` is the
machine-readable :attr:`OctonavError.code` (or the HTTP reason for routing errors), ``message`` the
sentence a user can act on. Request validation errors add ``details`` (FastAPI's list of problems).
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict
from starlette.exceptions import HTTPException as StarletteHTTPException

from app import errors

logger = logging.getLogger("octonav.api")

#: most specific first: the first class in an error's MRO found here decides its status
STATUS_BY_ERROR: dict[type[errors.OctonavError], int] = {
    errors.Unauthorized: 401,
    errors.NotFound: 404,
    errors.NoRoute: 404,
    errors.Conflict: 409,
    errors.PayloadTooLarge: 413,
    errors.UnsupportedMediaType: 415,
    errors.InvalidPointCloud: 422,
    errors.InvalidConfig: 422,
    errors.UnknownProfile: 422,
    errors.OutsideBuilding: 422,
    errors.DatabaseUnavailable: 503,
    errors.RouteTooCostly: 503,
    errors.OctonavError: 400,
}


class ErrorDetail(BaseModel):
    model_config = ConfigDict(use_attribute_docstrings=True)

    code: str
    """Machine-readable error code (e.g. ``not_found``, ``no_route``, ``payload_too_large``)."""
    message: str
    """What went wrong, in a sentence a user can act on."""
    details: list[dict[str, Any]] | None = None
    """Request validation problems (location, message), only for ``validation_error``."""


class ErrorResponse(BaseModel):
    """The body of every error response."""

    model_config = ConfigDict(use_attribute_docstrings=True)

    error: ErrorDetail


def status_for(error: errors.OctonavError) -> int:
    """HTTP status of an octonav error (its most specific mapped class)."""
    return next(STATUS_BY_ERROR[cls] for cls in type(error).__mro__ if cls in STATUS_BY_ERROR)


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries documenting the error body for ``statuses``."""
    return {status: {"model": ErrorResponse, "description": HTTPStatus(status).phrase} for status in statuses}


def error_response(status: int, code: str, message: str, **extra: Any) -> JSONResponse:
    body: dict[str, Any] = {"code": code, "message": message, **extra}
    headers = {"WWW-Authenticate": 'Bearer, ApiKey header="X-API-Key"'} if status == 401 else None
    return JSONResponse({"error": jsonable_encoder(body)}, status_code=status, headers=headers)


async def _octonav_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, errors.OctonavError)
    return error_response(status_for(exc), exc.code, str(exc))


async def _validation_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    details = [
        {"loc": list(problem.get("loc", ())), "msg": str(problem.get("msg", "")), "type": problem.get("type")}
        for problem in exc.errors()
    ]
    summary = "; ".join(f"{'.'.join(map(str, d['loc']))}: {d['msg']}" for d in details[:5])
    return error_response(422, "validation_error", f"invalid request: {summary}", details=details)


async def _http_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    status = HTTPStatus(exc.status_code)
    code = "payload_too_large" if exc.status_code == 413 else status.name.lower()
    message = (
        exc.detail if isinstance(exc.detail, str) and exc.detail != status.phrase else status.description
    )
    response = error_response(exc.status_code, code, message)
    response.headers.update(exc.headers or {})
    return response


async def _unexpected_error(_: Request, exc: Exception) -> JSONResponse:
    logger.exception("unexpected error", exc_info=exc)
    return error_response(500, "internal_error", "internal server error; the request was logged")


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(errors.OctonavError, _octonav_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected_error)

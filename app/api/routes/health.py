"""Liveness and readiness probes (no API key: load balancers and orchestrators call them)."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy.exc import SQLAlchemyError

from app.api.deps import DbUrl
from app.api.errors import error_responses
from app.api.schemas import Health, Ready
from app.db.migrate import current_revision, head_revision
from app.errors import DatabaseUnavailable

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="The process is up")
def healthz() -> Health:
    return Health(status="ok")


@router.get("/readyz", response_model=Ready, responses=error_responses(503), summary="Ready to serve")
def readyz(url: DbUrl) -> Ready:
    """Ready when the database answers and its schema is at the newest migration."""
    try:
        revision = current_revision(url)
    except SQLAlchemyError as exc:
        raise DatabaseUnavailable(f"database unreachable: {type(exc).__name__}") from exc
    head = head_revision()
    if revision != head:
        raise DatabaseUnavailable(
            f"database schema is at revision {revision}, not {head}; run `python -m app.db.migrate`"
        )
    return Ready(status="ready", revision=head)

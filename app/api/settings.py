"""Settings of the REST API (environment variables ``OCTONAV_*``; ``create_app`` arguments win)."""

from __future__ import annotations

from typing import Any

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.config import IngestConfig

GIB = 1024**3


class ApiSettings(BaseSettings):
    """Limits of the service; ``OCTONAV_MAX_UPLOAD_BYTES=...`` etc. in the environment."""

    model_config = SettingsConfigDict(env_prefix="OCTONAV_", use_attribute_docstrings=True)

    max_upload_bytes: int = Field(2 * GIB, ge=1)
    """Largest accepted request body of an upload (point cloud + trajectory + fields). [Units: bytes]"""
    max_points: int = Field(IngestConfig().max_points, ge=1)
    """Largest point count an uploaded header may claim; more is 413. [Units: points]"""
    max_json_bytes: int = Field(1024**2, ge=1)
    """Largest request body of every other endpoint (route queries, georeference). [Units: bytes]"""
    view_token_ttl_s: float = Field(900.0, gt=0, le=7 * 24 * 3600)
    """Lifetime of a viewer page's signed token. [Units: s]"""
    token_secret: str | None = Field(None, min_length=16, repr=False)
    """Secret that signs view tokens, shared by every API process; default a ``token.secret`` file in the
    data directory, made on first use."""
    header_timeout_s: float = Field(10.0, gt=0)
    """Time a client has for a request's line and headers, from connecting or from the previous
    response; then the connection is closed. [Units: s]"""
    keep_alive_timeout_s: float = Field(5.0, gt=0)
    """An idle keep-alive connection is closed after this. [Units: s]"""
    body_idle_timeout_s: float = Field(15.0, gt=0)
    """Longest wait for the next part of a request body; then 408. [Units: s]"""
    body_min_rate_bytes_s: float = Field(16 * 1024, ge=0)
    """Least average rate of a request body once ``body_grace_s`` have passed; slower is 408.
    [Units: bytes/s]"""
    body_grace_s: float = Field(10.0, ge=0)
    """Time a body may take before ``body_min_rate_bytes_s`` applies. [Units: s]"""
    route_time_budget_s: float = Field(5.0, gt=0)
    """Time one route query may take; beyond it the answer is 503 ``route_time_budget``. [Units: s]"""

    @classmethod
    def from_environment(cls, **overrides: Any) -> ApiSettings:
        """Defaults < ``$OCTONAV_*`` < ``overrides`` that are not None."""
        return cls(**{name: value for name, value in overrides.items() if value is not None})
